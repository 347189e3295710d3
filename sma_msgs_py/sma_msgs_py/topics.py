"""Topic and service names and QoS profiles of the rig: the one place that knows them.

Every topic carries a standard message from common_interfaces, so any ROS
tool (``ros2 topic echo``, Foxglove, PlotJuggler, a bag reader) reads it.

The names below are those of the default rig, ``rig``: its nodes run in the
namespace ``/rig``. A campaign with several rigs runs each rig's nodes in a
namespace of their own, ``/<rig id>``; :func:`in_rig` gives a name there, and
the nodes themselves use :func:`relative` names, which ROS resolves in their
namespace. Sim time is the one name outside the namespace (``/clock``, where
rclpy listens): every node of a rig other than ``rig`` remaps it to
``/<rig id>/clock``, so that two rigs' clocks never mix.
"""

import re

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    "DEFAULT_RIG",
    "check_rig_id",
    "in_rig",
    "relative",
    "rig_arguments",
    "SENSORS",
    "ACCELERATIONS",
    "ACCELERATIONS_TYPE",
    "EXCITATION",
    "ACTUATOR",
    "TRIAL",
    "TRUTH",
    "ACTIVE_GAIN",
    "DESIGNED_GAIN",
    "IDENTIFIED",
    "DAMAGE_REPORT",
    "RESULT_RECORDS",
    "CLOCK",
    "NEW_TRIAL",
    "DESIGN_GAIN",
    "STREAM_QOS",
    "BEST_EFFORT_STREAM_QOS",
    "LATCHED_QOS",
    "EVENT_QOS",
    "REPORT_QOS",
    "CLOCK_QOS",
    "RECORDS_QOS",
    "TOPIC_TYPES",
    "SAMPLE_TOPICS",
    "SAMPLE_QOS",
    "LATCHED_TOPICS",
    "RECORDED_QOS",
    "DIAGNOSTICS",
    "VIEWER_KEPT",
    "VIEWER_SERVICES",
    "REPLAY_CONTROLS",
    "default_name",
    "viewer_topic",
    "viewer_qos",
    "viewer_service",
]

#: The rig of nodes started without a namespace of their own.
DEFAULT_RIG = "rig"
_RIG_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*")

#: ``sensor_msgs/JointState``: noisy displacement (position) and velocity of every mass.
SENSORS = "/rig/sensors"
#: ``trajectory_msgs/JointTrajectory``: the accelerometers' readings of a sample, in the
#: ``accelerations`` of its one point (only on a layout with accelerometers).
ACCELERATIONS = "/rig/accelerations"
#: The type of :data:`ACCELERATIONS`. A bag holds the topic only if its trials have accelerometers.
ACCELERATIONS_TYPE = "trajectory_msgs/msg/JointTrajectory"
#: ``sensor_msgs/JointState``: the excitation ``u_c`` in ``effort``.
EXCITATION = "/rig/excitation"
#: ``sensor_msgs/JointState``: the actuator command ``u = u_c - F y`` in ``effort``.
ACTUATOR = "/rig/actuator_command"
#: ``diagnostic_msgs/DiagnosticArray``: the plant's trial announcements (running, complete, aborted).
TRIAL = "/rig/trial"
#: ``std_msgs/Float64MultiArray``: the emulator's ground truth, true M, D, K of the current trial.
TRUTH = "/rig/emulator_truth/structure"
#: ``std_msgs/Float64MultiArray``: the gain the controller applies, labelled with its mode.
ACTIVE_GAIN = "/rig/controller/active_gain"
#: ``std_msgs/Float64MultiArray``: a gain designed by the identifier, for the controller.
DESIGNED_GAIN = "/rig/identifier/designed_gain"
#: ``std_msgs/Float64MultiArray``: identified M, D, K of the last trial.
IDENTIFIED = "/rig/identified/structure"
#: ``diagnostic_msgs/DiagnosticArray``: one status per stiffness element.
DAMAGE_REPORT = "/rig/damage_report"
#: ``std_msgs/String``: every record the identifier stores (a trial's result, a discarded
#: trial, a designed gain) as JSON, so a driver on another host keeps a copy of the results
#: without sharing the identifier's file system.
RESULT_RECORDS = "/rig/identifier/records"
#: ``rosgraph_msgs/Clock``: the plant's sim time.
CLOCK = "/clock"
#: ``diagnostic_msgs/DiagnosticArray``: every node's heartbeat (outside every rig).
DIAGNOSTICS = "/diagnostics"

#: ``std_srvs/Trigger`` of the plant: start a new trial.
NEW_TRIAL = "/rig/plant/new_trial"
#: ``std_srvs/Trigger`` of the identifier: design the SMA gain from the design population.
DESIGN_GAIN = "/rig/identifier/design_gain"


def _keep_last(
    depth: int,
    reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE,
    durability: DurabilityPolicy = DurabilityPolicy.VOLATILE,
) -> QoSProfile:
    """A keep-last QoS profile of ``depth`` samples, reliable and volatile unless told."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability
    )


#: Sample streams: reliable with a deep history, so a subscriber that falls
#: behind (the identifier, a recorder, a tool) catches up without losing a
#: sample unless it lags by thousands. Not keep-all: a killed subscriber stays
#: matched until its DDS lease expires and would block a keep-all writer.
STREAM_QOS = _keep_last(5000)
#: For a subscriber on a lossy link (Wi-Fi, a congested network) that would
#: rather lose a sample than hold up the writer; it matches the reliable
#: writers too. A trial with a lost sample has a gap and is never identified.
BEST_EFFORT_STREAM_QOS = _keep_last(5000, reliability=ReliabilityPolicy.BEST_EFFORT)
#: State a late joiner must still get: the active and designed gains.
LATCHED_QOS = _keep_last(1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Per-trial events (announcements, truth): one trial's "complete" and the
#: next one's "running" follow each other closely, so none may overwrite
#: another. Volatile: a node that joins (or is restarted) mid-campaign must
#: not replay old trials; it cannot have their samples anyway.
EVENT_QOS = _keep_last(100)
#: Identification results and reports: the last few kept for late joiners.
REPORT_QOS = _keep_last(10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The identifier's stored records: a driver that joins (or resumes) late gets every one.
RECORDS_QOS = _keep_last(100_000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: As rclpy's own ``/clock`` subscription expects.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)

#: Every recorded rig topic and its ROS type, for recorders and tools (the identifier's
#: ``RESULT_RECORDS``, ``std_msgs/msg/String``, are its store, not data to record).
TOPIC_TYPES = {
    SENSORS: "sensor_msgs/msg/JointState",
    EXCITATION: "sensor_msgs/msg/JointState",
    ACTUATOR: "sensor_msgs/msg/JointState",
    TRIAL: "diagnostic_msgs/msg/DiagnosticArray",
    TRUTH: "std_msgs/msg/Float64MultiArray",
    ACTIVE_GAIN: "std_msgs/msg/Float64MultiArray",
    DESIGNED_GAIN: "std_msgs/msg/Float64MultiArray",
    IDENTIFIED: "std_msgs/msg/Float64MultiArray",
    DAMAGE_REPORT: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
    ACCELERATIONS: ACCELERATIONS_TYPE,
}

#: The topics whose messages carry a sample key ``<rig>/<trial>/<index>`` in ``header.frame_id``.
SAMPLE_TOPICS = (SENSORS, EXCITATION, ACTUATOR)

#: The sample subscriptions' QoS by reliability: ``best_effort`` on a lossy link.
SAMPLE_QOS = {"reliable": STREAM_QOS, "best_effort": BEST_EFFORT_STREAM_QOS}

#: Topics whose last message is state (the gains): a recorder writes it again at every file's start.
LATCHED_TOPICS = (ACTIVE_GAIN, DESIGNED_GAIN)

#: The QoS each rig topic is offered with, as recorded in a bag.
RECORDED_QOS = {
    SENSORS: STREAM_QOS,
    EXCITATION: STREAM_QOS,
    ACTUATOR: STREAM_QOS,
    TRIAL: EVENT_QOS,
    TRUTH: EVENT_QOS,
    ACTIVE_GAIN: LATCHED_QOS,
    DESIGNED_GAIN: LATCHED_QOS,
    IDENTIFIED: REPORT_QOS,
    DAMAGE_REPORT: REPORT_QOS,
    CLOCK: CLOCK_QOS,
    ACCELERATIONS: STREAM_QOS,
}


def check_rig_id(rig: str) -> str:
    """``rig`` if it can be a rig id (a one-level ROS namespace and a sample key's first part).

    Raises
    ------
    ValueError
        Otherwise, with a message that says what a rig id may hold.
    """
    if not isinstance(rig, str) or not _RIG_ID.fullmatch(rig):
        raise ValueError(
            f"rig id {rig!r} is not a one-level ROS namespace: a letter, then letters, digits or _"
        )
    return rig


def in_rig(name: str, rig: str) -> str:
    """The default rig's topic or service ``name`` in rig ``rig`` (``/rig/sensors`` -> ``/rig2/sensors``)."""
    if name == CLOCK:
        return name if rig == DEFAULT_RIG else f"/{rig}/clock"
    if relative(name) == name:
        raise ValueError(f"{name!r} is not a name of the default rig /{DEFAULT_RIG}")
    return f"/{rig}/{relative(name)}"


def relative(name: str) -> str:
    """The default rig's ``name`` relative to its namespace (``/rig/sensors`` -> ``sensors``).

    ``/clock`` stays absolute: rclpy's sim-time subscription uses it (see :func:`rig_arguments`).
    """
    prefix = f"/{DEFAULT_RIG}/"
    return name[len(prefix) :] if name.startswith(prefix) else name


def rig_arguments(rig: str) -> list:
    """The ``--ros-args`` that put a node into rig ``rig``: its namespace, and its clock if not ``rig``."""
    arguments = ["-r", f"__ns:=/{check_rig_id(rig)}"]
    if rig != DEFAULT_RIG:
        arguments += ["-r", f"{CLOCK}:={in_rig(CLOCK, rig)}"]
    return arguments


# -- what a live viewer (the live_view node, Foxglove) is shown --------------------------

#: State a viewer that subscribes late still gets: the last messages live_view keeps of
#: each topic (the writers' own history for the transient-local ones; the trial
#: announcements are volatile, so the last one is kept while some viewer watches them).
VIEWER_KEPT = {ACTIVE_GAIN: 1, DESIGNED_GAIN: 1, IDENTIFIED: 10, DAMAGE_REPORT: 10, TRIAL: 1}

#: ``std_srvs/Trigger`` services a viewer may call, in every rig.
VIEWER_SERVICES = (NEW_TRIAL, DESIGN_GAIN)

#: The ``std_srvs/Trigger`` services ``bag_replay`` offers under its own name (``~/pause``, ...).
REPLAY_CONTROLS = ("pause", "resume", "toggle_paused", "play_next")
_REPLAY_NODE = "bag_replay"


def default_name(name: str) -> str | None:
    """The default rig's name of ``name``, a rig topic or service of any rig; None if it is none.

    ``/rig1/sensors`` -> ``/rig/sensors``; ``/rig1/clock`` and ``/clock`` -> ``/clock``.
    """
    if name == CLOCK:
        return CLOCK
    rig, _, rest = name[1:].partition("/")
    if not rest or not _RIG_ID.fullmatch(rig):
        return None
    if rest == "clock":  # a rig's own sim time (rig_arguments)
        return CLOCK
    candidate = f"/{DEFAULT_RIG}/{rest}"
    return candidate if candidate in TOPIC_TYPES or candidate in VIEWER_SERVICES else None


def viewer_topic(name: str, type_name: str) -> bool:
    """Whether a live viewer is shown topic ``name`` of type ``type_name``: a rig topic of any
    rig (as the rig or ``bag_replay`` publishes it), or ``/diagnostics``."""
    if name == DIAGNOSTICS:
        return type_name == "diagnostic_msgs/msg/DiagnosticArray"
    default = default_name(name)
    return default in TOPIC_TYPES and TOPIC_TYPES[default] == type_name


def viewer_qos(name: str) -> QoSProfile:
    """The QoS live_view subscribes to viewer topic ``name`` with.

    Sample streams (and the accelerometers' readings) best-effort with a history of their own,
    so that a viewer that cannot keep up never holds back a reliable writer; the rest as
    recorded (the transient-local topics then hand over their history on subscription).
    """
    default = default_name(name)
    if default in SAMPLE_TOPICS or default == ACCELERATIONS:
        return BEST_EFFORT_STREAM_QOS
    if default in RECORDED_QOS:
        return RECORDED_QOS[default]
    return QoSProfile(depth=10)


def viewer_service(name: str, type_name: str) -> bool:
    """Whether a live viewer may call service ``name``: a rig's trial and design triggers, or
    ``bag_replay``'s playback controls (``/bag_replay/pause``, in any namespace)."""
    if type_name != "std_srvs/srv/Trigger":
        return False
    if default_name(name) in VIEWER_SERVICES:
        return True
    *_, node, control = name.split("/")
    return node == _REPLAY_NODE and control in REPLAY_CONTROLS
