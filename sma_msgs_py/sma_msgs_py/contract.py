"""The plant contract: what a plant (the emulator or a real rig) must keep to work with the rig's
controller and identifier, declared once.

The converters (:mod:`sma_msgs_py.convert`) read and write the trial announcement and the sample
messages from these tables, ``docs/connecting_a_rig.md`` states them for a rig author (a test
checks that page against them), and ``sma-rig check-plant`` checks a running plant against them.
The topic names and QoS are :mod:`sma_msgs_py.topics`'; the label texts :mod:`sma_msgs_py.labels`'.
"""

from dataclasses import dataclass
from typing import Any

from rclpy.qos import QoSProfile

from . import topics
from .labels import CASE_LABEL, DESIGN_LABEL, POPULATIONS, SENSOR_KINDS

__all__ = [
    "Field",
    "TRIAL_STATES",
    "TRIAL_FIELDS",
    "TRIAL_STATUS",
    "SAMPLE_KEY",
    "SAMPLE_HEADER",
    "Stream",
    "SAMPLE_STREAMS",
    "KIND_ARRAYS",
    "ACCELERATION",
    "ACCELERATION_STREAM",
    "stream",
    "Endpoint",
    "PLANT_ENDPOINTS",
    "sample_period_ns",
]


@dataclass(frozen=True)
class Field:
    """One field of a contract message.

    Attributes
    ----------
    name : str
        The key (announcement) or message field (samples).
    type : type
        ``int``, ``float`` or ``str`` (the announcement's values travel as text and are parsed
        to this type); ``float`` for a sample array's entries.
    unit : str
        SI unit; empty for a count, an id or a name.
    meaning : str
    choices : tuple of str
        The only values allowed, if not empty.
    minimum : int, optional
        The smallest value allowed, for an integer.
    required : bool
        Whether an announcement without the key is refused; an optional key that is missing
        reads as empty text.
    """

    name: str
    type: type
    unit: str
    meaning: str
    choices: tuple = ()
    minimum: int | None = None
    required: bool = True

    def parse(self, text: str) -> Any:
        """The value ``text`` holds; ``ValueError`` naming the field if it is not one."""
        try:
            value = self.type(text)
        except (TypeError, ValueError):
            raise ValueError(
                f"{self.name!r} is {text!r}, not of type {self.type.__name__}"
            ) from None
        if self.choices and value not in self.choices:
            raise ValueError(f"{self.name!r} is {text!r}, not one of {', '.join(self.choices)}")
        if self.minimum is not None and value < self.minimum:
            raise ValueError(f"{self.name!r} is {text!r}, below {self.minimum}")
        return value


#: A trial is announced ``running``, then once ``complete`` (every sample published) or ``aborted``.
TRIAL_STATES = ("running", "complete", "aborted")
#: The name of the one ``DiagnosticStatus`` of a trial announcement.
TRIAL_STATUS = "rig/trial"

#: Every key of a trial announcement, in the order the plant writes them; all but the layout's
#: (``sensors``, ``actuators``) are required, and a missing layout key means today's layout.
TRIAL_FIELDS = (
    Field("rig", str, "", "rig id, the plant's namespace; the first part of every sample key"),
    Field(
        "trial",
        int,
        "",
        "trial id, never reused by this rig's plant; the second part of every sample key",
        minimum=0,
    ),
    Field(
        "population",
        str,
        "",
        "random-stream key of the trial: the controller draws its excitation from "
        "(seed, population, index)",
        choices=POPULATIONS,
    ),
    Field("index", int, "", "trial number within its population (random-stream key)", minimum=0),
    Field("seed", int, "", "root seed of the trial's random streams", minimum=0),
    Field(
        "samples", int, "", "number of samples the trial has (indices 0 .. samples-1)", minimum=1
    ),
    Field("rate_hz", float, "Hz", "sample rate; the identifier identifies at this rate"),
    Field(
        "label",
        str,
        "",
        f"population the identifier files the trial under: {DESIGN_LABEL!r} or "
        f"{CASE_LABEL!r} (open_loop/healthy, ...)",
    ),
    Field("state", str, "", "where the trial is", choices=TRIAL_STATES),
    Field("dofs", int, "", "number of masses N; must equal the nodes' structure.dofs", minimum=1),
    Field(
        "start_ns",
        int,
        "ns",
        "sim time of sample 0: the header.stamp of the trial's first sensor sample",
        minimum=0,
    ),
    Field("note", str, "", "why the trial was aborted; empty otherwise"),
    Field(
        "sensors",
        str,
        "",
        "the sensor channels in order, <dof>:<kind> separated by commas, kind one of "
        f"{', '.join(SENSOR_KINDS)} (1:acceleration,3:displacement); empty or missing: "
        "a displacement, then a velocity, on every mass",
        required=False,
    ),
    Field(
        "actuators",
        str,
        "",
        "the DOFs that carry an actuator, in the order of the input vector, separated by "
        "commas (3); empty or missing: an actuator on every mass",
        required=False,
    ),
)

#: ``header.frame_id`` of every sample message, both directions.
SAMPLE_KEY = "<rig>/<trial>/<index>"


@dataclass(frozen=True)
class Stream:
    """A sample stream: its topic and the ``JointState`` arrays it fills (the others are empty)."""

    topic: str
    arrays: tuple  # of Field, each an array of N entries (one per mass)


#: The fields every sample message carries besides its arrays.
SAMPLE_HEADER = (
    Field(
        "header.stamp",
        int,
        "ns",
        "sim time of the sample: start_ns + index * round(1e9 / rate_hz); the controller's "
        "answers carry the stamp of the sensor sample they answer",
    ),
    Field("header.frame_id", str, "", f"the sample key {SAMPLE_KEY}"),
    Field("name", str, "", "the masses, m1 .. mN"),
)

#: The sample streams of the loop.
SAMPLE_STREAMS = (
    Stream(
        topics.SENSORS,
        (
            Field("position", float, "m", "displacement z_i of mass i (measured, noisy)"),
            Field("velocity", float, "m/s", "velocity z'_i of mass i (measured, noisy)"),
        ),
    ),
    Stream(
        topics.EXCITATION,
        (Field("effort", float, "N", "excitation force u_c on mass i"),),
    ),
    Stream(
        topics.ACTUATOR,
        (Field("effort", float, "N", "commanded actuator force u = u_c - F y on mass i"),),
    ),
)

#: The ``JointState`` array of the sensor stream that carries each sensor kind but acceleration.
KIND_ARRAYS = dict(zip(SENSOR_KINDS[:2], (f.name for f in SAMPLE_STREAMS[0].arrays)))

#: The sensor kind that travels on :data:`ACCELERATION_STREAM` rather than in the ``JointState``.
ACCELERATION = SENSOR_KINDS[2]

#: The accelerometers' stream, ``trajectory_msgs/msg/JointTrajectory``: one message per sample of a
#: layout with accelerometers, published just before that sample's ``JointState``, with the same
#: header (stamp and sample key); none on a layout without.
ACCELERATION_STREAM = (
    Field("joint_names", str, "", "the masses, m1 .. mN"),
    Field(
        "points[0].accelerations",
        float,
        "m/s^2",
        "acceleration z''_i of mass i (measured, noisy, read just before the hold update); "
        "NaN on a mass without an accelerometer",
    ),
)


def stream(topic: str) -> Stream:
    """The :class:`Stream` of sample topic ``topic``."""
    return next(s for s in SAMPLE_STREAMS if s.topic == topic)


@dataclass(frozen=True)
class Endpoint:
    """A topic or service of the loop, seen from the plant.

    ``role``: ``writes``, ``reads`` or ``serves`` (for the plant); ``required``: whether the
    controller and identifier need the plant to keep it; ``qos``: the profile the plant offers
    (writes) or asks for (reads), None for a service.
    """

    name: str
    type: str
    role: str
    required: bool
    qos: QoSProfile | None
    meaning: str


def _topic(name: str, role: str, required: bool, meaning: str) -> Endpoint:
    """A topic endpoint, with the type and QoS :mod:`sma_msgs_py.topics` gives it."""
    return Endpoint(
        name, topics.TOPIC_TYPES[name], role, required, topics.RECORDED_QOS[name], meaning
    )


#: What the plant writes, reads and serves (the default rig's names).
PLANT_ENDPOINTS = (
    _topic(topics.TRIAL, "writes", True, "trial announcements: running, then complete or aborted"),
    _topic(topics.SENSORS, "writes", True, "one sensor sample per index, in index order"),
    _topic(
        topics.ACCELERATIONS,
        "writes",
        False,
        "a layout with accelerometers: their readings of each sample, just before its sensor sample",
    ),
    _topic(topics.ACTUATOR, "reads", True, "the controller's command for each sensor sample"),
    Endpoint(
        topics.NEW_TRIAL,
        "std_srvs/srv/Trigger",
        "serves",
        True,
        None,
        "start a trial: success and the trial id as message, or failure and why",
    ),
    _topic(
        topics.TRUTH,
        "writes",
        False,
        "an emulator's true M, D, K of the trial; a real rig has none",
    ),
    _topic(topics.CLOCK, "writes", False, "sim time, for nodes run with use_sim_time"),
)


def sample_period_ns(rate_hz: float) -> int:
    """The spacing of two samples' stamps at ``rate_hz``, in whole nanoseconds."""
    return round(1e9 / rate_hz)
