"""The text the rig writes into standard messages: matrix layout labels and the sample key.

``std_msgs/Float64MultiArray`` matrices carry a label and the names of the
stacked matrices in their first layout dimension, ``<label>:<names>`` (see
:func:`sma_msgs_py.convert.matrices_message`; the label alone is refused):

- ``emulator_truth/trial/<trial id>:M,D,K``: the plant's true M, D, K of a trial
  (optional: a rig without a ground truth publishes none);
- ``gain/<mode>:F``: a gain F, active at the controller or designed by the identifier;
- ``identified/trial/<trial id>/<population label>:M,D,K``: an identified M, D, K.

The functions below give and read the label part (before the ``:``).

A trial announcement names its random-stream population (one of :data:`POPULATIONS`) and the
population label the identifier files it under: :data:`DESIGN_LABEL`, or ``<case>/healthy``
and ``<case>/damaged`` (:data:`CASE_LABEL`).

Sample messages carry the key ``<rig>/<trial>/<index>`` in ``header.frame_id``
(:class:`sma_msgs_py.convert.SampleKey`). :func:`key_of_cdr` reads it from a
serialized message without decoding the rest, for a recorder that takes its
messages raw.

A trial announcement may declare the rig's layout (:func:`channels_text`,
:func:`actuators_text`): its sensor channels ``<dof>:<kind>`` and the DOFs that carry an
actuator; text that is empty or missing declares today's layout
(:func:`every_mass_channels`, :func:`every_mass_actuators`).
"""

from collections.abc import Sequence
from typing import Any, Literal

__all__ = [
    "Channels",
    "POPULATIONS",
    "DESIGN_LABEL",
    "CASE_LABEL",
    "truth_label",
    "truth_trial",
    "gain_label",
    "gain_mode",
    "identified_label",
    "identified_trial",
    "population_label",
    "parse_sample_key",
    "stamped_header",
    "key_of_cdr",
    "trial_of",
    "SENSOR_KINDS",
    "every_mass_channels",
    "every_mass_actuators",
    "channels_text",
    "actuators_text",
    "parse_channels",
    "parse_actuators",
]

#: A layout's sensor channels, ``(dof, kind)`` pairs (DOFs from 1), as announced.
Channels = Sequence[tuple[int, str]]

#: Random-stream keys of a trial: ``design`` is the healthy open-loop population the gains are
#: designed from.
POPULATIONS = ("design", "healthy", "damaged")
#: The population label of the design trials, which the identifier's ``design_gain`` designs from.
DESIGN_LABEL = "design"
#: The population label of a case's healthy or damaged trials (``open_loop/healthy``, ...).
CASE_LABEL = "<case>/<healthy|damaged>"

_TRUTH = "emulator_truth/trial/"
_GAIN = "gain/"
_IDENTIFIED = "identified/trial/"


def truth_label(trial: int) -> str:
    """Label of the emulator's truth of ``trial``."""
    return f"{_TRUTH}{trial}"


def truth_trial(label: str) -> int | None:
    """The trial id of a truth label; None for another label.

    Raises
    ------
    ValueError
        For a truth label whose trial id is not an integer.
    """
    return int(label.rsplit("/", 1)[1]) if label.startswith(_TRUTH) else None


def gain_label(mode: str) -> str:
    """Label of a gain for feedback ``mode``."""
    return f"{_GAIN}{mode}"


def gain_mode(label: str) -> str:
    """The feedback mode of a gain label."""
    return label.split("/", 1)[-1]


def identified_label(trial: int, population: str) -> str:
    """Label of the identified matrices of ``trial``, filed under ``population``."""
    return f"{_IDENTIFIED}{trial}/{population}"


def identified_trial(label: str) -> tuple[int, str] | None:
    """``(trial id, population label)`` of an identified label; None for another label."""
    if not label.startswith(_IDENTIFIED):
        return None
    trial, _, population = label[len(_IDENTIFIED) :].partition("/")
    return int(trial), population


def population_label(case: str, population: str) -> str:
    """The label a case's ``healthy`` or ``damaged`` trials are filed under (:data:`CASE_LABEL`)."""
    return f"{case}/{population}"


def parse_sample_key(text: str) -> tuple[str, int, int]:
    """``(rig, trial, index)`` of a sample key ``<rig>/<trial>/<index>``.

    Raises
    ------
    ValueError
        If ``text`` is no sample key, or its trial or index is negative; the message says which.
    """
    parts = text.rsplit("/", 2)
    try:
        if len(parts) != 3 or not parts[0]:
            raise ValueError
        rig, trial, index = parts[0], int(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"frame_id {text!r} is not a sample key <rig>/<trial>/<index>") from None
    if trial < 0 or index < 0:
        raise ValueError(f"frame_id {text!r} has a negative trial or index")
    return rig, trial, index


def stamped_header(data: bytes) -> tuple[int, int, str, int] | None:
    """``(sec, nanosec, frame_id, end of frame_id)`` of the ``std_msgs/Header`` that leads a
    serialized (CDR, either byte order) stamped message; None if the bytes hold none.

    Encapsulation (4 bytes), stamp (8), then frame_id as a length-prefixed, NUL-ended string:
    read without decoding the rest.
    """
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order: Literal["little", "big"] = "little" if data[1] == 1 else "big"
    sec = int.from_bytes(data[4:8], order, signed=True)
    nanosec = int.from_bytes(data[8:12], order)
    length = int.from_bytes(data[12:16], order)
    end = 16 + length
    if length < 1 or data[end - 1 : end] != b"\x00":
        return None
    try:
        return sec, nanosec, bytes(data[16 : end - 1]).decode("ascii"), end
    except UnicodeDecodeError:
        return None


def key_of_cdr(data: bytes) -> tuple[int, int] | None:
    """``(trial, index)`` of the sample key in a serialized stamped message, or None."""
    header = stamped_header(data)
    if header is None:
        return None
    try:
        _, trial, index = parse_sample_key(header[2])
    except ValueError:
        return None
    return trial, index


def trial_of(msg: Any) -> int | None:
    """The trial id in a sample message's (or its CDR bytes') key, or None (not a sample, or a malformed key)."""
    if isinstance(msg, bytes):
        key = key_of_cdr(msg)
        return None if key is None else key[0]
    if not hasattr(msg, "header"):
        return None
    try:
        return parse_sample_key(msg.header.frame_id)[1]
    except ValueError:
        return None


#: Sensor kinds; the index of each is the order of the derivative it reads.
SENSOR_KINDS = ("displacement", "velocity", "acceleration")


def every_mass_channels(dofs: int) -> tuple:
    """Today's sensor channels: a displacement on every mass, then a velocity on every mass."""
    masses = range(1, dofs + 1)
    return tuple((d, "displacement") for d in masses) + tuple((d, "velocity") for d in masses)


def every_mass_actuators(dofs: int) -> tuple:
    """Today's actuators: one on every mass."""
    return tuple(range(1, dofs + 1))


def channels_text(channels: Channels) -> str:
    """``1:displacement,3:acceleration``: the announcement's text of ``(dof, kind)`` channels."""
    return ",".join(f"{dof}:{kind}" for dof, kind in channels)


def actuators_text(actuators: Sequence[int]) -> str:
    """``1,3``: the announcement's text of the DOFs that carry an actuator."""
    return ",".join(str(dof) for dof in actuators)


def _announced_dof(text: str, dofs: int | None, what: str) -> int:
    try:
        dof = int(text)
    except ValueError:
        raise ValueError(f"{what} names DOF {text!r}, not an integer") from None
    if dofs is not None and not 1 <= dof <= dofs:
        raise ValueError(f"{what} names DOF {dof}, out of range 1..{dofs}")
    return dof


def parse_channels(text: str, dofs: int | None) -> tuple:
    """The ``(dof, kind)`` channels of :func:`channels_text`'s text; empty text: today's.

    ``dofs`` None (the text of a config key, checked later with the structure): no range check,
    and empty text is the empty tuple.

    Raises
    ------
    ValueError
        For an item that is no ``<dof>:<kind>``, an unknown kind, a DOF out of 1..``dofs``
        or a channel given twice; the message says which.
    """
    if not text:
        return () if dofs is None else every_mass_channels(dofs)
    channels = []
    for item in text.split(","):
        dof, sep, kind = item.partition(":")
        if not sep or kind not in SENSOR_KINDS:
            raise ValueError(
                f"channel {item!r} is not <dof>:<kind> with kind one of {', '.join(SENSOR_KINDS)}"
            )
        channels.append((_announced_dof(dof, dofs, f"channel {item!r}"), kind))
    if len(set(channels)) != len(channels):
        raise ValueError(f"a channel appears twice in {text!r}")
    return tuple(channels)


def parse_actuators(text: str, dofs: int) -> tuple:
    """The actuated DOFs of :func:`actuators_text`'s text; empty text: today's.

    Raises
    ------
    ValueError
        For a DOF that is no integer or out of 1..``dofs``, or one given twice.
    """
    if not text:
        return every_mass_actuators(dofs)
    actuators = tuple(_announced_dof(item, dofs, "an actuator") for item in text.split(","))
    if len(set(actuators)) != len(actuators):
        raise ValueError(f"an actuator appears twice in {text!r}")
    return actuators
