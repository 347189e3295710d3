"""The MCAP Metadata records a rig bag file carries, and the trial they describe.

Every ``<name>_<k>.mcap`` file of a rig bag holds one trial and these MCAP
Metadata records (string-to-string maps, indexed in the summary). At the start
of the file, before any message: ``rig_trial`` (start), ``rig_bag``,
``rosbag2``; after the last message: ``rig_trial`` (end), ``rosbag2``.

``rosbag2`` -- as rosbag2's MCAP storage plugin writes it: ``serialized_metadata``
    (the bag's metadata YAML, see :mod:`.metadata`, as it stands with this file
    included) and ``ROS_DISTRO``. Written when the file is opened (the file at
    ``message_count: 0``) and again just before it is closed; a reader takes the
    last one, as rosbag2 does.

``rig_bag`` -- the bag's ``custom_data`` (``rig_bag: "1"``, campaign,
    population, ...) plus ``rig_bag_name`` and ``rig_file_index``, so a bare
    ``.mcap`` file still says which bag and trial it belongs to.

``rig_trial`` with ``event: start`` -- written when the trial starts, before its
    first message: ``trial_id``, ``population``, ``file_index``,
    ``status: recording``, ``wall_time_ns`` and the keyword arguments of
    ``start_trial`` (as strings).

``rig_trial`` with ``event: end`` -- written when the trial ends, after its last
    message: the same identity keys, the final ``status`` (``ok``, ``failed``,
    ``aborted``...), ``message_count``, ``first_log_time_ns``,
    ``last_log_time_ns``, ``wall_time_ns`` and the keyword arguments of
    ``end_trial``. :func:`~sma_nodes.bag.repair.repair_bag` writes one with
    ``status: aborted``, ``repaired: "1"`` and ``repair_note`` for a trial that
    was cut.

A file with a ``start`` record and no ``end`` record is a trial that did not
finish.
"""

import time
from dataclasses import dataclass, field

__all__ = ["RIG_BAG", "RIG_TRIAL", "ROSBAG2", "TrialRecord", "end_record", "trial_from_records"]

ROSBAG2 = "rosbag2"
RIG_BAG = "rig_bag"
RIG_TRIAL = "rig_trial"
RIG_BAG_FORMAT = "1"
#: The key of ``custom_data`` and of the ``rig_trial`` records that holds the population's label
#: (``open_loop/healthy``); the file format calls it ``population``, as the shipped bags do.
LABEL_KEY = "population"

# Keys of rig_trial records that are not free-form trial info.
RESERVED_TRIAL_KEYS = frozenset(
    {
        "event",
        "trial_id",
        LABEL_KEY,
        "file_index",
        "status",
        "wall_time_ns",
        "message_count",
        "first_log_time_ns",
        "last_log_time_ns",
        "repaired",
        "repair_note",
    }
)


@dataclass
class TrialRecord:
    """One trial of a bag, from the ``rig_trial`` records of its file."""

    trial_id: str
    label: str  # the population's label, open_loop/healthy
    status: str  # 'recording' (no end record), 'ok', 'failed', 'aborted', ...
    file: str  # file name inside the bag directory
    file_index: int
    message_count: int
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None
    repaired: bool = False
    info: dict = field(default_factory=dict)  # start_trial / end_trial keyword arguments

    @property
    def finished(self) -> bool:
        """True if the trial has an end record (it may still say ``aborted`` or ``failed``)."""
        return self.status != "recording"


def _int(value: str | None) -> int | None:
    try:
        return int(value) if value not in (None, "") else None
    except ValueError:
        return None


def stringify(values: dict, where: str) -> dict:
    """Keyword arguments as the string map an MCAP Metadata record holds."""
    out = {}
    for key, value in values.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"{where}: record key {key!r} is not a non-empty string")
        out[key] = value if isinstance(value, str) else str(value)
    return out


def end_record(
    trial_id: str,
    label: str,
    file_index: int | str,
    status: str,
    message_count: int,
    first_log_time_ns: int | None,
    last_log_time_ns: int | None,
    **extra: str,
) -> dict:
    """The ``rig_trial`` record that ends a trial's file, as the writer and a repair write it."""
    return {
        "event": "end",
        "trial_id": trial_id,
        LABEL_KEY: label,
        "file_index": str(file_index),
        "status": status,
        "message_count": str(message_count),
        "first_log_time_ns": "" if first_log_time_ns is None else str(first_log_time_ns),
        "last_log_time_ns": "" if last_log_time_ns is None else str(last_log_time_ns),
        "wall_time_ns": str(time.time_ns()),
        **extra,
    }


def trial_from_records(
    records: list, file: str, file_index: int, message_count: int
) -> TrialRecord | None:
    """The trial of one file from its ``rig_trial`` records (dicts, in file order); None if none."""
    starts = [r for r in records if r.get("event") == "start"]
    ends = [r for r in records if r.get("event") == "end"]
    if not starts and not ends:
        return None
    start = starts[0] if starts else {}
    end = ends[-1] if ends else {}
    both = {**start, **end}
    info = {k: v for k, v in start.items() if k not in RESERVED_TRIAL_KEYS}
    info.update({k: v for k, v in end.items() if k not in RESERVED_TRIAL_KEYS})
    recorded_index = _int(both.get("file_index"))
    return TrialRecord(
        trial_id=both.get("trial_id", ""),
        label=both.get(LABEL_KEY, ""),
        status=end.get("status", "recording") if end else "recording",
        file=file,
        file_index=recorded_index if recorded_index is not None else file_index,
        message_count=message_count,
        first_log_time_ns=_int(end.get("first_log_time_ns")),
        last_log_time_ns=_int(end.get("last_log_time_ns")),
        repaired=end.get("repaired") == "1",
        info=info,
    )
