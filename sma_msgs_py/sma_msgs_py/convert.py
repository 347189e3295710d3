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
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from . import labels, topics
from .contract import ACCELERATION, KIND_ARRAYS, TRIAL_FIELDS, TRIAL_STATES, TRIAL_STATUS, stream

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
    "joint_channels",
    "acceleration_channels",
    "merge_channels",
    "acceleration_message",
    "read_accelerations",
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
    #: sensors: the message's channels in order ([z; z'] by default); forces: one per actuator
    values: np.ndarray


#: The ``JointState`` arrays, in the order of the message.
_ARRAYS = ("position", "velocity", "effort")
#: The arrays of a ``JointTrajectoryPoint``, in the order of the message.
_POINT_ARRAYS = ("positions", "velocities", "accelerations", "effort")


def joint_channels(channels: labels.Channels) -> tuple:
    """Indices into the sensor vector of the channels ``/rig/sensors`` carries: the
    displacements and velocities (the accelerations travel in :func:`acceleration_message`)."""
    return tuple(i for i, (_, kind) in enumerate(channels) if kind in KIND_ARRAYS)


def acceleration_channels(channels: labels.Channels) -> tuple:
    """Indices into the sensor vector of the accelerometers (``/rig/accelerations``)."""
    return tuple(i for i, (_, kind) in enumerate(channels) if kind == ACCELERATION)


def merge_channels(
    channels: labels.Channels, joint_values: ArrayLike, accelerations: ArrayLike = ()
) -> np.ndarray:
    """The sensor vector of ``channels``, in order, from the values of the two messages."""
    values = np.empty(len(channels))
    values[list(joint_channels(channels))] = np.asarray(joint_values, dtype=float)
    values[list(acceleration_channels(channels))] = np.asarray(accelerations, dtype=float)
    return values


def _places(dofs: int, kind: str, devices) -> tuple:
    """``(array, entry)`` of each value of a ``sensor`` or ``force`` sample, in order.

    ``devices``: the ``(dof, kind)`` sensor channels (a sensor ``JointState`` carries those of
    :func:`joint_channels`) or the actuated DOFs; None for today's.
    """
    if kind == "sensor":
        channels = labels.every_mass_channels(dofs) if devices is None else devices
        return tuple((KIND_ARRAYS[k], d - 1) for d, k in channels if k in KIND_ARRAYS)
    actuators = labels.every_mass_actuators(dofs) if devices is None else devices
    return tuple((_FORCE_ARRAY, d - 1) for d in actuators)


def _joint_state(key: SampleKey, stamp_ns: int, dofs: int) -> JointState:
    msg = JointState()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = key.encode()
    msg.name = dof_names(dofs)
    return msg


def _placed_message(key, stamp_ns, dofs, places, values) -> JointState:
    """A JointState with ``values`` at ``places``: each array used holds N entries, NaN where
    that mass carries no such device."""
    msg = _joint_state(key, stamp_ns, dofs)
    arrays = {name: [math.nan] * dofs for name, _ in places}
    for (name, entry), value in zip(places, np.asarray(values, dtype=float).ravel().tolist()):
        arrays[name][entry] = value
    for name, entries in arrays.items():
        setattr(msg, name, entries)
    return msg


#: Values per DOF of a ``sensor`` or ``force`` sample of today's layout: ``[z; z']``, one force
#: on every mass.
_PER_DOF = {"sensor": 2, "force": 1}


def _sample_message(kind: str, key: SampleKey, stamp_ns: int, values, dofs, devices) -> JointState:
    """The ``sensor`` or ``force`` JointState of ``values`` on the layout's ``devices`` (the
    sensor channels or the actuated DOFs; None: today's, then ``dofs`` follows from the values)."""
    values = np.asarray(values, dtype=float)
    if dofs is None and devices is not None:
        raise ValueError(f"a layout's {kind} message needs its dofs")
    dofs = values.size // _PER_DOF[kind] if dofs is None else dofs
    return _placed_message(key, stamp_ns, dofs, _places(dofs, kind, devices), values)


def sensor_message(
    key: SampleKey,
    stamp_ns: int,
    measured: ArrayLike,
    dofs: int | None = None,
    channels: tuple | None = None,
) -> JointState:
    """The displacement and velocity channels ``measured`` as a JointState: displacements in
    ``position``, velocities in ``velocity``, NaN where a mass has no such sensor, an array
    empty if the layout has no sensor of its kind.

    ``channels``: the layout's ``(dof, kind)`` channels, None for today's ``[z; z']`` (then
    ``dofs`` defaults to half the values); ``measured`` holds the values of its
    :func:`joint_channels`, in order (an accelerometer's travel in :func:`acceleration_message`).
    """
    return _sample_message("sensor", key, stamp_ns, measured, dofs, channels)


def force_message(
    key: SampleKey,
    stamp_ns: int,
    forces: ArrayLike,
    dofs: int | None = None,
    actuators: tuple | None = None,
) -> JointState:
    """Forces (excitation or actuator command) in ``effort``, NaN on a mass without an actuator.

    ``actuators``: the DOF of each force, None for one on every mass (then ``dofs`` defaults to
    the number of forces).
    """
    return _sample_message("force", key, stamp_ns, forces, dofs, actuators)


def _check_joint_state(msg: JointState, dofs: int, places) -> Sample:
    key = SampleKey.parse(msg.header.frame_id)
    if list(msg.name) != dof_names(dofs):
        raise MessageError("names", f"joint names {list(msg.name)} are not {dof_names(dofs)}")
    used = [name for name in _ARRAYS if any(name == n for n, _ in places)]
    arrays = {}
    for name in used:
        arrays[name] = np.asarray(getattr(msg, name), dtype=float)
        if arrays[name].size != dofs:
            raise MessageError("length", f"{name} has {arrays[name].size} entries, expected {dofs}")
    values = np.array([arrays[name][entry] for name, entry in places])
    if not np.all(np.isfinite(values)):
        raise MessageError("non_finite", f"{'/'.join(used)} holds NaN or inf")
    for name in used:
        placed = {entry for n, entry in places if n == name}
        for entry, value in enumerate(arrays[name]):
            if entry not in placed and not math.isnan(value):
                raise MessageError(
                    "layout",
                    f"{name}[{entry}] holds {value} where the layout has no such device "
                    "(NaN expected)",
                )
    return Sample(key, to_ns(msg.header.stamp), values)


# the JointState array of a force (excitation, command) sample, as the contract has it
(_FORCE_ARRAY,) = (f.name for f in stream(topics.ACTUATOR).arrays)


def _read_sample(kind: str, msg: JointState | bytes, dofs: int, devices) -> Sample:
    """The validated ``sensor`` or ``force`` sample of a JointState or its CDR bytes."""
    if isinstance(msg, bytes):
        return _codec(dofs, kind, devices).decode(msg)
    return _check_joint_state(msg, dofs, _places(dofs, kind, devices))


def read_sensor(msg: JointState, dofs: int, channels: tuple | None = None) -> Sample:
    """Validated sensor sample; ``values``: those of the :func:`joint_channels` of ``channels``
    in order (None: today's, ``[z; z']``).

    ``msg``: a JointState or its CDR bytes.
    """
    return _read_sample("sensor", msg, dofs, channels)


def read_force(msg: JointState, dofs: int, actuators: tuple | None = None) -> Sample:
    """Validated force sample from ``effort``, one value per actuator (None: one on every mass).

    ``msg``: a JointState or its CDR bytes.
    """
    return _read_sample("force", msg, dofs, actuators)


def acceleration_message(
    key: SampleKey, stamp_ns: int, accelerations: ArrayLike, dofs: int, channels: labels.Channels
) -> JointTrajectory:
    """The accelerometers' readings of one sample (:data:`sma_msgs_py.contract.ACCELERATION_STREAM`).

    A ``trajectory_msgs/JointTrajectory`` with the sample's header and the masses' names, and one
    point whose ``accelerations`` hold z''_i, NaN on a mass without an accelerometer; its other
    arrays are empty and ``time_from_start`` is zero. ``accelerations``: the values of the
    :func:`acceleration_channels` of ``channels``, in order.
    """
    msg = JointTrajectory()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = key.encode()
    msg.joint_names = dof_names(dofs)
    entries = [math.nan] * dofs
    dofs_of = [channels[i][0] for i in acceleration_channels(channels)]
    for dof, value in zip(dofs_of, np.asarray(accelerations, dtype=float).ravel().tolist()):
        entries[dof - 1] = value
    msg.points = [JointTrajectoryPoint(accelerations=entries)]
    return msg


def read_accelerations(
    msg: JointTrajectory | bytes, dofs: int, channels: labels.Channels
) -> Sample:
    """Validated accelerometer sample; ``values``: the :func:`acceleration_channels` of
    ``channels`` in order. ``msg``: a JointTrajectory or its CDR bytes."""
    if isinstance(msg, bytes):
        return _codec(dofs, ACCELERATION, tuple(channels)).decode(msg)
    return _check_trajectory(msg, dofs, channels)


def _check_trajectory(msg: JointTrajectory, dofs: int, channels: labels.Channels) -> Sample:
    key = SampleKey.parse(msg.header.frame_id)
    if list(msg.joint_names) != dof_names(dofs):
        raise MessageError(
            "names", f"joint names {list(msg.joint_names)} are not {dof_names(dofs)}"
        )
    if len(msg.points) != 1:
        raise MessageError("length", f"{len(msg.points)} trajectory points, expected 1")
    (point,) = msg.points
    entries = np.asarray(point.accelerations, dtype=float)
    if entries.size != dofs:
        raise MessageError("length", f"accelerations has {entries.size} entries, expected {dofs}")
    places = [channels[i][0] - 1 for i in acceleration_channels(channels)]
    values = entries[places]
    if not np.all(np.isfinite(values)):
        raise MessageError("non_finite", "accelerations holds NaN or inf")
    unplaced = np.delete(entries, places)
    if not np.all(np.isnan(unplaced)):
        raise MessageError(
            "layout",
            f"accelerations holds {unplaced[~np.isnan(unplaced)].tolist()} on masses without an "
            "accelerometer (NaN expected)",
        )
    return Sample(key, to_ns(msg.header.stamp), values)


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
def _codec(dofs: int, kind: str, devices: tuple | None) -> "SampleCodec":
    return SampleCodec(dofs, kind, devices)


class SampleCodec:
    """CDR bytes of the sensor or force ``JointState`` of an N-DOF rig, or of its accelerometer
    ``JointTrajectory`` (:func:`acceleration_message`), without message objects.

    Parameters
    ----------
    dofs : int
    kind : str
        ``sensor`` (the arrays of the channels' kinds), ``force`` (``effort``) or
        ``acceleration`` (the point's ``accelerations``).
    devices : tuple, optional
        The sensor channels ``(dof, kind)`` or the actuated DOFs, in the order of the values;
        None for today's layout (``acceleration``: the channels, of which it carries the
        accelerometers).
    """

    def __init__(self, dofs: int, kind: str, devices: tuple | None = None):
        self.dofs = dofs
        self._trajectory = kind == ACCELERATION
        self._devices = devices
        if self._trajectory:
            channels = devices or ()
            self.places = tuple(("accelerations", d - 1) for d, k in channels if k == ACCELERATION)
        else:
            self.places = _places(dofs, kind, devices)
        arrays = _POINT_ARRAYS if self._trajectory else _ARRAYS
        used = [name for name in arrays if any(name == n for n, _ in self.places)]
        self._counts = [dofs if name in used else 0 for name in arrays]
        # where each value sits among the arrays' entries, and the entries that must be NaN
        offsets = {name: used.index(name) * dofs for name in used}
        self._slots = [offsets[name] + entry for name, entry in self.places]
        self._unplaced = sorted(set(range(len(used) * dofs)) - set(self._slots))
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
        if self._trajectory:
            add("I", 4, 1, 4)  # one point
        for count in self._counts:
            add("I", 4, count, 4)
            for _ in range(count):
                add("d", 8, None, 8)
        if self._trajectory:  # the point's time_from_start: zero
            add("i", 4, 0, 4)
            add("I", 4, 0, 4)
        return struct.Struct("".join(fmt)), fixed, tuple(expected), doubles

    def encode(self, key: SampleKey, stamp_ns: int, values: ArrayLike) -> bytes:
        """The serialized message :func:`sensor_message`, :func:`force_message` or
        :func:`acceleration_message` would build."""
        frame = key.encode().encode() + b"\x00"
        head = (
            _CDR_LE
            + struct.pack("<iII", stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, len(frame))
            + frame
        )
        pad = _pad(len(head), 4)
        layout, fixed, expected, doubles = self._tails[(len(head) + pad - 4) % 8]
        items: list = [None] * (len(fixed) + len(doubles))
        for index, value in zip(fixed, expected):
            items[index] = value
        entries = [math.nan] * len(doubles)
        for slot, value in zip(self._slots, np.asarray(values, dtype=float).ravel().tolist()):
            entries[slot] = value
        for index, value in zip(doubles, entries):
            items[index] = value
        return head + _ZEROS[:pad] + layout.pack(*items)

    def decode(self, data: bytes | memoryview) -> Sample:
        """The validated sample in ``data``, as :func:`read_sensor` / :func:`read_force` /
        :func:`read_accelerations` give it.

        Raises
        ------
        MessageError
            As the readers do; ``cdr`` if the bytes are no JointState (JointTrajectory) at all.
        """
        sample = self._decode_fast(bytes(data))
        if sample is not None:
            return sample
        if self._trajectory:
            try:
                trajectory = deserialize_message(bytes(data), JointTrajectory)
            except Exception as exc:  # rclpy's RMWError for bytes that are no JointTrajectory
                raise MessageError("cdr", f"not a serialized JointTrajectory: {exc}") from None
            return _check_trajectory(trajectory, self.dofs, self._devices or ())
        try:
            msg = deserialize_message(bytes(data), JointState)
        except Exception as exc:  # rclpy raises its RMWError for bytes that are no JointState
            raise MessageError("cdr", f"not a serialized JointState: {exc}") from None
        return _check_joint_state(msg, self.dofs, self.places)

    def _decode_fast(self, data: bytes):
        """The sample if ``data`` is a little-endian message of this layout, valid; else None."""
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
        entries = [items[i] for i in doubles]
        values = np.array([entries[slot] for slot in self._slots])
        if not np.isfinite(values).all() or not all(math.isnan(entries[i]) for i in self._unplaced):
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
    ``seed``); ``label`` names the population the identifier files it under;
    ``sensors`` and ``actuators`` the layout, as :mod:`sma_msgs_py.labels` writes it
    (empty: today's).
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
    sensors: str = ""  # empty: today's layout
    actuators: str = ""  # empty: an actuator on every mass

    STATES = TRIAL_STATES

    @property
    def channels(self) -> tuple:
        """The ``(dof, kind)`` sensor channels the plant declared, in order (today's if none)."""
        return labels.parse_channels(self.sensors, self.dofs)

    @property
    def actuator_dofs(self) -> tuple:
        """The DOFs the plant declared to carry an actuator, in order (every mass if none)."""
        return labels.parse_actuators(self.actuators, self.dofs)


def trial_message(info: TrialInfo, stamp_ns: int) -> DiagnosticArray:
    """The announcement of ``info``; an optional key left empty (today's layout) is not
    written, so today's announcement is the one written before the layout's keys existed."""
    level = {"running": DiagnosticStatus.OK, "complete": DiagnosticStatus.OK}.get(
        info.state, DiagnosticStatus.WARN
    )
    status = DiagnosticStatus(
        level=level, name=TRIAL_STATUS, message=info.state, hardware_id=info.rig
    )
    status.values = _key_values(
        {
            f.name: getattr(info, f.name)
            for f in TRIAL_FIELDS
            if f.required or getattr(info, f.name) != ""
        }
    )
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = to_time(stamp_ns)
    return msg


def read_trial(msg: DiagnosticArray) -> TrialInfo:
    """The announcement in ``msg``, every required field of the contract present and of its
    type, and its layout (if declared) one of ``dofs`` masses.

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
            if not contract_field.required:
                continue
            raise MessageError(
                "layout", f"trial announcement field {contract_field.name!r} is missing"
            )
        try:
            fields[contract_field.name] = contract_field.parse(values[contract_field.name])
        except ValueError as exc:
            raise MessageError("layout", f"trial announcement field {exc}") from None
    info = TrialInfo(**fields)
    for name, parsed in (("sensors", "channels"), ("actuators", "actuator_dofs")):
        try:
            getattr(info, parsed)
        except ValueError as exc:
            raise MessageError(
                "layout", f"trial announcement field {name!r} is {getattr(info, name)!r}: {exc}"
            ) from None
    return info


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
