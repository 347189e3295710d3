"""Typed conversions between the rig's numpy arrays and standard ROS messages.

Every reader validates what it gets and raises :class:`MessageError` with a
reason and a ``kind`` (for counting rejections per kind) instead of letting a
malformed message reach the numerics.

Sample messages (``sensor_msgs/JointState``) name the DOF ``m1..mN``; their
``header.frame_id`` carries the sample key ``<rig>/<trial>/<index>``, so that
trials are assembled by sample index, never by arrival order, and the plant
can tell its own controller's commands from a stranger's.

The per-sample loop skips message objects: :class:`SampleCodec` writes the
CDR bytes of a sample message (``Publisher.publish`` takes them) and reads
the bytes a raw subscription takes. Those are the bytes of the very same
standard ``JointState``; a message that is not laid out as the codec writes
it is decoded by rclpy and checked as any other, so every reader validates
alike whichever path a message takes.
"""

import functools
import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from numpy.typing import ArrayLike
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from . import labels, topics
from .contract import TRIAL_FIELDS, TRIAL_STATES, TRIAL_STATUS, stream

__all__ = [
    "MessageError",
    "SampleKey",
    "dof_names",
    "to_time",
    "to_ns",
    "Sample",
    "sensor_message",
    "read_sensor",
    "force_message",
    "read_force",
    "SampleCodec",
    "sample_key",
    "joint_count",
    "matrices_message",
    "read_matrices",
    "TrialInfo",
    "trial_message",
    "read_trial",
    "NOT_AVAILABLE",
    "ElementReport",
    "damage_report_message",
    "read_damage_report",
    "record_message",
    "read_record",
]


class MessageError(ValueError):
    """A malformed message; ``kind`` names the class of defect."""

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind


@dataclass(frozen=True, order=True)
class SampleKey:
    """Which rig, trial and sample a message belongs to."""

    rig: str
    trial: int
    index: int

    def encode(self) -> str:
        return f"{self.rig}/{self.trial}/{self.index}"

    @classmethod
    def parse(cls, text: str) -> "SampleKey":
        try:
            return cls(*labels.parse_sample_key(text))
        except ValueError as exc:
            raise MessageError("key", str(exc)) from None


def dof_names(dofs: int) -> list:
    return [f"m{i + 1}" for i in range(dofs)]


def to_time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass(frozen=True)
class Sample:
    """One decoded sample message."""

    key: SampleKey
    stamp_ns: int
    values: np.ndarray  # sensors: [z; z'] (2N,), forces: (N,)


def _joint_state(key: SampleKey, stamp_ns: int, dofs: int) -> JointState:
    msg = JointState()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = key.encode()
    msg.name = dof_names(dofs)
    return msg


def sensor_message(key: SampleKey, stamp_ns: int, measured: ArrayLike) -> JointState:
    """``measured = [z; z']`` as a JointState (position = displacement, velocity = velocity)."""
    values = np.asarray(measured, dtype=float)
    dofs = values.size // 2
    msg = _joint_state(key, stamp_ns, dofs)
    msg.position = values[:dofs].tolist()
    msg.velocity = values[dofs:].tolist()
    return msg


def force_message(key: SampleKey, stamp_ns: int, forces: ArrayLike) -> JointState:
    """Forces (excitation or actuator command) in ``effort``."""
    values = np.asarray(forces, dtype=float)
    msg = _joint_state(key, stamp_ns, values.size)
    msg.effort = values.tolist()
    return msg


def _check_joint_state(msg: JointState, dofs: int, fields) -> Sample:
    key = SampleKey.parse(msg.header.frame_id)
    if list(msg.name) != dof_names(dofs):
        raise MessageError("names", f"joint names {list(msg.name)} are not {dof_names(dofs)}")
    arrays = []
    for name in fields:
        values = np.asarray(getattr(msg, name), dtype=float)
        if values.size != dofs:
            raise MessageError("length", f"{name} has {values.size} entries, expected {dofs}")
        arrays.append(values)
    values = np.concatenate(arrays)
    if not np.all(np.isfinite(values)):
        raise MessageError("non_finite", f"{'/'.join(fields)} holds NaN or inf")
    return Sample(key, to_ns(msg.header.stamp), values)


# the JointState arrays of a sensor and of a force (excitation, command) sample, as the contract has them
_SENSOR_FIELDS = tuple(f.name for f in stream(topics.SENSORS).arrays)
_FORCE_FIELDS = tuple(f.name for f in stream(topics.ACTUATOR).arrays)


def read_sensor(msg: JointState, dofs: int) -> Sample:
    """Validated sensor sample; ``values = [z; z']``. ``msg``: a JointState or its CDR bytes."""
    if isinstance(msg, bytes):
        return _codec(dofs, "sensor").decode(msg)
    return _check_joint_state(msg, dofs, _SENSOR_FIELDS)


def read_force(msg: JointState, dofs: int) -> Sample:
    """Validated force sample from ``effort``. ``msg``: a JointState or its CDR bytes."""
    if isinstance(msg, bytes):
        return _codec(dofs, "force").decode(msg)
    return _check_joint_state(msg, dofs, _FORCE_FIELDS)


def joint_count(msg: JointState) -> int:
    """How many joints a JointState (or its CDR bytes) names; 0 if the bytes say nothing readable."""
    if not isinstance(msg, bytes):
        return len(msg.name)
    try:
        end = 16 + struct.unpack_from("<I", msg, 12)[0]
        return struct.unpack_from("<I", msg, end + _pad(end, 4))[0]
    except struct.error:
        return 0


_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
_ZEROS = bytes(8)


def _pad(offset: int, alignment: int) -> int:
    """Padding before an item aligned to ``alignment`` at ``offset`` (CDR aligns from the body, after 4 bytes)."""
    return -(offset - 4) % alignment


@functools.cache
def _codec(dofs: int, kind: str) -> "SampleCodec":
    return SampleCodec(dofs, kind)


class SampleCodec:
    """CDR bytes of the sensor or force ``JointState`` of an N-DOF rig, without message objects.

    Parameters
    ----------
    dofs : int
    kind : str
        ``sensor`` (``position`` and ``velocity``) or ``force`` (``effort``).
    """

    def __init__(self, dofs: int, kind: str):
        self.dofs = dofs
        self.fields = {"sensor": _SENSOR_FIELDS, "force": _FORCE_FIELDS}[kind]
        self._counts = [dofs if f in self.fields else 0 for f in ("position", "velocity", "effort")]
        # what follows frame_id, for either 8-byte phase of its start: one struct, read in one call
        self._tails = {phase: self._tail(phase) for phase in (0, 4)}

    def _tail(self, phase):
        """``(layout, fixed item indices, their values, value indices)`` of the names and arrays."""
        fmt: list[str] = ["<"]
        fixed: list[int] = []
        expected: list = []
        doubles: list[int] = []
        offset = phase

        def add(code, size, value=None, align=1):
            nonlocal offset
            pad = -offset % align
            fmt.append("x" * pad + code)
            offset += pad + size
            index = len(fixed) + len(doubles)
            if value is None:
                doubles.append(index)
            else:
                fixed.append(index)
                expected.append(value)

        add("I", 4, self.dofs, 4)
        for name in dof_names(self.dofs):
            text = name.encode() + b"\x00"
            add("I", 4, len(text), 4)
            add(f"{len(text)}s", len(text), text)
        for count in self._counts:
            add("I", 4, count, 4)
            for _ in range(count):
                add("d", 8, None, 8)
        return struct.Struct("".join(fmt)), fixed, tuple(expected), doubles

    def encode(self, key: SampleKey, stamp_ns: int, values: ArrayLike) -> bytes:
        """The serialized message :func:`sensor_message` or :func:`force_message` would build."""
        frame = key.encode().encode() + b"\x00"
        head = (
            _CDR_LE
            + struct.pack("<iII", stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, len(frame))
            + frame
        )
        pad = _pad(len(head), 4)
        layout, fixed, expected, doubles = self._tails[(len(head) + pad - 4) % 8]
        items = [None] * (len(fixed) + len(doubles))
        for index, value in zip(fixed, expected):
            items[index] = value
        for index, value in zip(doubles, np.asarray(values, dtype=float).ravel().tolist()):
            items[index] = value
        return head + _ZEROS[:pad] + layout.pack(*items)

    def decode(self, data: bytes | memoryview) -> Sample:
        """The validated sample in ``data``, as :func:`read_sensor` / :func:`read_force` give it.

        Raises
        ------
        MessageError
            As the readers do; ``cdr`` if the bytes are no JointState at all.
        """
        sample = self._decode_fast(bytes(data))
        if sample is not None:
            return sample
        try:
            msg = deserialize_message(bytes(data), JointState)
        except Exception as exc:  # rclpy raises its RMWError for bytes that are no JointState
            raise MessageError("cdr", f"not a serialized JointState: {exc}") from None
        return _check_joint_state(msg, self.dofs, self.fields)

    def _decode_fast(self, data: bytes):
        """The sample if ``data`` is a little-endian JointState of this layout, valid; else None."""
        head = _stamped_key(data)
        if head is None:
            return None
        key, sec, nanosec, end = head
        offset = end + _pad(end, 4)
        layout, fixed, expected, doubles = self._tails[(offset - 4) % 8]
        if len(data) < offset + layout.size:
            return None
        items = layout.unpack_from(data, offset)
        if [items[i] for i in fixed] != list(expected):
            return None
        values = np.array([items[i] for i in doubles])
        if not np.isfinite(values).all():
            return None
        return Sample(key, sec * 1_000_000_000 + nanosec, values)


def _stamped_key(data: bytes):
    """``(key, sec, nanosec, end of frame_id)`` of little-endian CDR bytes of a stamped sample; else None."""
    header = labels.stamped_header(data) if data[:4] == _CDR_LE else None
    if header is None:
        return None
    sec, nanosec, frame_id, end = header
    try:
        return SampleKey.parse(frame_id), sec, nanosec, end
    except MessageError:
        return None


def sample_key(data: bytes) -> SampleKey | None:
    """The :class:`SampleKey` in serialized sample bytes (any dofs), without decoding the rest; None
    if the bytes carry none (big-endian bytes included)."""
    head = _stamped_key(bytes(data))
    return None if head is None else head[0]


def matrices_message(label: str, matrices: dict) -> Float64MultiArray:
    """Same-shape matrices stacked, with a labelled layout.

    ``layout.dim`` is ``[<label>:<name,name,...>, rows, cols]``; for example
    ``identified:M,D,K`` (3), ``rows`` (N), ``cols`` (N).
    """
    names = list(matrices)
    stack = np.array([np.asarray(matrices[n], dtype=float) for n in names])
    count, rows, cols = stack.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(
            label=f"{label}:{','.join(names)}", size=count, stride=count * rows * cols
        ),
        MultiArrayDimension(label="rows", size=rows, stride=rows * cols),
        MultiArrayDimension(label="cols", size=cols, stride=cols),
    ]
    msg.data = stack.ravel().tolist()
    return msg


def read_matrices(
    msg: Float64MultiArray, label: str | None = None
) -> tuple[str, dict[str, np.ndarray]]:
    """``(label, {name: matrix})`` from :func:`matrices_message`'s layout."""
    dims = msg.layout.dim
    if (
        len(dims) != 3
        or ":" not in dims[0].label
        or [d.label for d in dims[1:]] != ["rows", "cols"]
    ):
        raise MessageError(
            "layout", f"layout {[d.label for d in dims]} is not [<label>:<names>, rows, cols]"
        )
    found, names = dims[0].label.split(":", 1)
    names = names.split(",")
    if label is not None and found != label:
        raise MessageError("layout", f"matrices labelled {found!r}, expected {label!r}")
    shape = (dims[0].size, dims[1].size, dims[2].size)
    data = np.asarray(msg.data, dtype=float)
    if len(names) != shape[0] or data.size != math.prod(shape) or msg.layout.data_offset != 0:
        raise MessageError(
            "length", f"{data.size} values do not fill the layout {shape} of {names}"
        )
    if not np.all(np.isfinite(data)):
        raise MessageError("non_finite", "matrix data holds NaN or inf")
    stack = data.reshape(shape)
    return found, {name: stack[i] for i, name in enumerate(names)}


def _key_values(values: dict) -> list:
    return [KeyValue(key=k, value=str(v)) for k, v in values.items()]


def _values(status: DiagnosticStatus) -> dict:
    return {kv.key: kv.value for kv in status.values}


@dataclass(frozen=True)
class TrialInfo:
    """A trial as the plant announces it: one attribute per field of
    :data:`sma_msgs_py.contract.TRIAL_FIELDS`, in its order (their meanings are there).

    ``population`` and ``index`` key the trial's random streams (with
    ``seed``); ``label`` names the population the identifier files it under.
    """

    rig: str
    trial: int
    population: str
    index: int
    seed: int
    samples: int
    rate_hz: float
    label: str
    state: str  # running | complete | aborted
    dofs: int
    start_ns: int
    note: str = ""

    STATES = TRIAL_STATES


def trial_message(info: TrialInfo, stamp_ns: int) -> DiagnosticArray:
    level = {"running": DiagnosticStatus.OK, "complete": DiagnosticStatus.OK}.get(
        info.state, DiagnosticStatus.WARN
    )
    status = DiagnosticStatus(
        level=level, name=TRIAL_STATUS, message=info.state, hardware_id=info.rig
    )
    status.values = _key_values({f.name: getattr(info, f.name) for f in TRIAL_FIELDS})
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = to_time(stamp_ns)
    return msg


def read_trial(msg: DiagnosticArray) -> TrialInfo:
    """The announcement in ``msg``, every field of the contract present and of its type.

    Raises
    ------
    MessageError
        ``layout``, naming the first field that is missing or malformed.
    """
    statuses = [s for s in msg.status if s.name == TRIAL_STATUS]
    if len(statuses) != 1:
        raise MessageError(
            "layout",
            f"a trial announcement holds one '{TRIAL_STATUS}' status, got {len(statuses)}",
        )
    values = _values(statuses[0])
    fields: dict[str, Any] = {}
    for contract_field in TRIAL_FIELDS:
        if contract_field.name not in values:
            raise MessageError(
                "layout", f"trial announcement field {contract_field.name!r} is missing"
            )
        try:
            fields[contract_field.name] = contract_field.parse(values[contract_field.name])
        except ValueError as exc:
            raise MessageError("layout", f"trial announcement field {exc}") from None
    return TrialInfo(**fields)


#: A damage report's ``T_true`` where the rig gave no ground truth.
NOT_AVAILABLE = "n/a"


@dataclass(frozen=True)
class ElementReport:
    """The damage statistic of one stiffness element.

    ``T_true`` is None where the rig gave no ground truth (``n/a`` in the message).
    """

    name: str
    mean_healthy: float
    std_healthy: float
    n_healthy: int
    mean_present: float
    std_present: float
    n_present: int
    T: float
    T_true: float | None
    p: float
    verdict: str  # changed | unchanged
    extra: dict = field(default_factory=dict)


def damage_report_message(stamp_ns: int, elements: list, populations: str) -> DiagnosticArray:
    """One ``DiagnosticStatus`` per element: WARN where the element changed."""
    msg = DiagnosticArray()
    msg.header.stamp = to_time(stamp_ns)
    for e in elements:
        level = DiagnosticStatus.OK if e.verdict == "unchanged" else DiagnosticStatus.WARN
        status = DiagnosticStatus(
            level=level,
            name=f"rig/damage/{e.name}",
            message=f"{e.verdict} (T={e.T:.2f}, p={e.p:.3g})",
            hardware_id=populations,
        )
        values = {
            k: getattr(e, k)
            for k in ElementReport.__dataclass_fields__
            if k not in ("name", "extra")
        }
        if e.T_true is None:
            values["T_true"] = NOT_AVAILABLE
        status.values = _key_values({**values, **e.extra})
        msg.status.append(status)
    return msg


def read_damage_report(msg: DiagnosticArray) -> list:
    reports = []
    for status in msg.status:
        if not status.name.startswith("rig/damage/"):
            continue
        values = _values(status)
        known = {k for k in ElementReport.__dataclass_fields__ if k not in ("name", "extra")}
        try:
            fields: dict[str, Any] = {
                k: (
                    int(values[k])
                    if k.startswith("n_")
                    else values[k]
                    if k == "verdict"
                    else None
                    if k == "T_true" and values[k] == NOT_AVAILABLE
                    else float(values[k])
                )
                for k in known
            }
        except (KeyError, ValueError) as exc:
            raise MessageError(
                "layout", f"damage report field {exc} is missing or malformed"
            ) from None
        extra = {k: v for k, v in values.items() if k not in known}
        reports.append(ElementReport(name=status.name.rsplit("/", 1)[1], extra=extra, **fields))
    return reports


def _record_name(name: str) -> str:
    path = PurePosixPath(name)
    if path.is_absolute() or ".." in path.parts or path.suffix != ".json" or not path.parts:
        raise MessageError(
            "layout", f"a record is named by a relative path to a .json file, got {name!r}"
        )
    return str(path)


def record_message(name: str, document: dict) -> String:
    """A stored record (``name``: its path relative to the result store) as JSON text."""
    return String(
        data=json.dumps({"name": _record_name(name), "document": document}, allow_nan=False)
    )


def read_record(msg: String) -> tuple[str, dict]:
    """``(name, document)`` of a stored record; :class:`MessageError` if it is not one."""
    try:
        record = json.loads(msg.data)
        name, document = record["name"], record["document"]
    except (ValueError, TypeError, KeyError) as exc:
        raise MessageError(
            "layout", f"a record is JSON with a name and a document: {exc}"
        ) from None
    if not isinstance(name, str) or not isinstance(document, dict):
        raise MessageError("layout", "a record's name is text and its document an object")
    return _record_name(name), document
