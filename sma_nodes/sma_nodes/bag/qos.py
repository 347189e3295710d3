"""QoS profiles in rosbag2's metadata version 9 form.

Jazzy's rosbag2_storage (``qos.cpp``, ``convert<Rosbag2QoS>::encode``) writes
each offered profile as a mapping, policies by their rmw string names::

    - history: keep_last
      depth: 100
      reliability: reliable
      durability: volatile
      deadline:
        sec: 0
        nsec: 0
      lifespan: {sec, nsec}
      liveliness: automatic
      liveliness_lease_duration: {sec, nsec}
      avoid_ros_namespace_conventions: false

``metadata.yaml`` holds this list as YAML under ``offered_qos_profiles``; an MCAP
channel holds the same list dumped to a string in its ``offered_qos_profiles``
metadata entry.

A profile can be given as such a mapping (policy names or the rmw integers of
version 8; durations as ``{sec, nsec}`` or integer nanoseconds; missing keys
take the values of ``rclcpp::QoS(10)``, which is also the profile of
``None``), as an ``rclpy.qos.QoSProfile``, or as a list of those (one per
publisher). Durations are kept as given: ``0`` is rmw's "unspecified".

The policy names and the version-9 form are rosbags' (``rosbags.interfaces``
enums, ``rosbags.rosbag2.metadata.dump_qos_v9``), so what the rig writes is
what rosbags reads. The checks stay here: rosbags' ``parse_qos`` takes an
unknown policy for ``unknown`` and a missing key for a ``KeyError``, where a
profile given to the writer must be refused with a reason naming the topic.
"""

from collections.abc import Mapping
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import dump_qos_v9

from .errors import BagError

__all__ = ["QosLike", "normalize_qos", "qos_list"]

QosLike = Any  # Mapping[str, Any] | rclpy.qos.QoSProfile | list of those | None

# rmw_qos_*_policy_t values (version 8 integers) -> rmw_qos_*_policy_to_str names; Jazzy's rmw
# has no name for the deprecated manual_by_node liveliness.
_ENUMS = {
    "history": QosHistory,
    "reliability": QosReliability,
    "durability": QosDurability,
    "liveliness": QosLiveliness,
}
_POLICIES = {
    kind: {m.value: m.name.lower() for m in enum if m.name != "MANUAL_BY_NODE"}
    for kind, enum in _ENUMS.items()
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_KEYS = (
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)
_DEFAULT = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": 0,
    "lifespan": 0,
    "liveliness": "system_default",
    "liveliness_lease_duration": 0,
    "avoid_ros_namespace_conventions": False,
}


def _policy(kind: str, value: Any, where: str) -> str:
    names = _POLICIES[kind]
    if hasattr(value, "value") and not isinstance(value, (str, int)):  # an enum member
        value = value.value
    if isinstance(value, bool):
        raise BagError(f"{where}: QoS {kind} {value!r} is not a policy")
    if isinstance(value, int):
        if value not in names:
            raise BagError(f"{where}: QoS {kind} {value} is not an rmw value ({sorted(names)})")
        return names[value]
    if isinstance(value, str):
        name = value.strip().lower()
        if name not in names.values():
            raise BagError(
                f"{where}: QoS {kind} {value!r} is not one of {', '.join(sorted(names.values()))}"
            )
        return name
    raise BagError(f"{where}: QoS {kind} {value!r} is not a policy name or value")


def _duration(key: str, value: Any, where: str) -> dict:
    if hasattr(value, "nanoseconds"):  # rclpy.duration.Duration
        value = int(value.nanoseconds)
    if isinstance(value, Mapping):
        try:
            sec, nsec = int(value["sec"]), int(value["nsec"])
        except (KeyError, TypeError, ValueError):
            raise BagError(
                f"{where}: QoS {key} {dict(value)!r} needs integer sec and nsec"
            ) from None
        if sec < 0 or not 0 <= nsec:
            raise BagError(f"{where}: QoS {key} {dict(value)!r} is negative")
        return {"sec": sec, "nsec": nsec}
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return {"sec": value // 1_000_000_000, "nsec": value % 1_000_000_000}
    raise BagError(f"{where}: QoS {key} {value!r} is not a duration (ns or {{sec, nsec}})")


def normalize_qos(profile: Any, where: str = "topic") -> dict:
    """One profile as the ordered version-9 mapping rosbag2 writes."""
    if profile is None:
        source: dict = {}
    elif isinstance(profile, Mapping):
        unknown = sorted(set(profile) - set(_KEYS))
        if unknown:
            raise BagError(
                f"{where}: unknown QoS key(s) {', '.join(map(str, unknown))}; "
                f"known: {', '.join(_KEYS)}"
            )
        source = dict(profile)
    elif all(hasattr(profile, k) for k in ("history", "depth", "reliability", "durability")):
        source = {k: getattr(profile, k) for k in _KEYS}  # rclpy.qos.QoSProfile
    else:
        raise BagError(f"{where}: QoS {profile!r} is neither a mapping nor a QoSProfile")
    merged = {**_DEFAULT, **source}
    fields: dict = {}
    for key in _KEYS:
        value = merged[key]
        if key in _POLICIES:
            fields[key] = _ENUMS[key][_policy(key, value, where).upper()]
        elif key in _DURATIONS:
            fields[key] = QosTime(**_duration(key, value, where))
        elif key == "depth":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BagError(f"{where}: QoS depth {value!r} is not a non-negative integer")
            fields[key] = int(value)
        else:
            if not isinstance(value, bool):
                raise BagError(f"{where}: QoS {key} {value!r} is not a boolean")
            fields[key] = value
    return dict(dump_qos_v9([Qos(**fields)])[0])


def qos_list(qos: QosLike, where: str = "topic") -> list:
    """The ``offered_qos_profiles`` list of a topic from one profile, a list of them or None."""
    if isinstance(qos, (list, tuple)):
        return [normalize_qos(p, where) for p in qos]
    return [normalize_qos(qos, where)]
