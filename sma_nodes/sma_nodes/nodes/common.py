"""What every rig node shares: its rig, counting rejected messages, heartbeats, and ``main``."""

import os
import signal
import socket
import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from sma_msgs_py import topics

from ..core.support.environment import limit_blas_threads
from ..core.support.errors import SmaError, prefixed, report_user_error

__all__ = [
    "checked_rig_id",
    "rig_of",
    "rig_publisher",
    "sample_subscription",
    "Rejections",
    "Diagnostics",
    "steady_timer",
    "StopSignals",
    "init_rclpy",
    "create_node",
    "start_node",
    "security_requested",
    "run_node",
]


def checked_rig_id(rig: str) -> str:
    """``rig`` if it can name a rig (:func:`sma_msgs_py.topics.check_rig_id`).

    Raises
    ------
    SmaError
        If it cannot, with the reason.
    """
    with prefixed("", ValueError, SmaError):
        return topics.check_rig_id(rig)


def rig_of(node) -> str:
    """The rig ``node`` belongs to: the id of its namespace ``/<rig id>``.

    Raises
    ------
    SmaError
        If the namespace cannot be a rig's, or if the node would hear
        another rig's sim time (``/clock`` not remapped into its rig).
    """
    namespace = node.get_namespace()
    try:
        rig = topics.check_rig_id(namespace[1:])
    except ValueError as exc:
        raise SmaError(
            f"{node.get_name()} runs in namespace {namespace!r}, and {exc}; "
            "start it with -r __ns:=/rig2, say"
        ) from None
    clock, own = node.resolve_topic_name(topics.CLOCK), topics.in_rig(topics.CLOCK, rig)
    if clock != own:
        raise SmaError(
            f"{node.get_name()} of rig {rig} would use sim time on {clock}, not its rig's {own}: "
            f"start it with --ros-args {' '.join(topics.rig_arguments(rig))}"
        )
    return rig


def rig_publisher(node, msg_type, topic: str, qos):
    """A publisher of ``node`` on its rig's ``topic``, named relative to the node's namespace."""
    return node.create_publisher(msg_type, topics.relative(topic), qos)


def sample_subscription(node, msg_type, topic: str, callback):
    """A subscription of ``node`` to the sample stream on its rig's ``topic`` (stream QoS),
    taken serialized: ``callback`` gets the bytes a sample codec reads, no message object."""
    return node.create_subscription(
        msg_type, topics.relative(topic), callback, topics.STREAM_QOS, raw=True
    )


class Rejections:
    """Counts dropped messages per kind (the heartbeat's ``rejected_<kind>``) and logs each
    kind once per trial, with its reason, not once per message.

    ``trial`` is the trial id the message belongs to; messages of no known
    trial (None) are logged once per kind.
    """

    def __init__(self, logger, what: str):
        self._logger = logger
        self._what = what
        self.counts = {}
        self._logged = set()  # (kind, trial id)

    def __call__(self, kind: str, reason: str, trial: int | None = None) -> None:
        if (kind, trial) not in self._logged:
            self._logged.add((kind, trial))
            self._logger.warning(f"rejecting {self._what} ({kind}): {reason}")
        self.counts[kind] = self.counts.get(kind, 0) + 1

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def steady_timer(node, period_s: float, callback):
    """A timer on the steady clock: it ticks whether or not sim time advances."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


class Diagnostics:
    """Publishes a node's counters on ``/diagnostics`` once a second: a heartbeat and a tally.

    ``counters()`` returns ``{name: int}``; WARN while any is non-zero;
    ``state()`` returns more ``{name: int}`` that are not faults. The
    status also says how many of ``inputs`` (subscriptions) no publisher is
    matched with yet. The timer runs on the steady clock, so it ticks even
    when sim time stands still.
    """

    def __init__(self, node, counters, inputs=(), outputs=(), state=None):
        self._node = node
        self._counters = counters
        self._state = state or dict  # values that say how far the node is, not faults
        self.inputs = list(inputs)  # a node may add one it comes to need, or remove it
        self._outputs = dict(outputs)  # name -> publisher
        self._publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # which process speaks: two nodes of one name on a domain show as two instances
        self._instance = f"{socket.gethostname()}:{os.getpid()}"
        steady_timer(node, 1.0, self.publish)

    def publish(self) -> None:
        values = {k: int(v) for k, v in self._counters().items()}
        # subscriptions no publisher is matched with yet (the node is still being discovered)
        values["unmatched_inputs"] = sum(s.get_publisher_count() == 0 for s in self.inputs)
        level = DiagnosticStatus.WARN if any(values.values()) else DiagnosticStatus.OK
        status = DiagnosticStatus(
            level=level,
            name=self._node.get_fully_qualified_name().lstrip("/"),
            message=f"{sum(values.values())} fault(s) counted",
        )
        # readers matched at this node's writers: what a driver must wait for before publishing matters
        readers = {
            f"readers_{name}": p.get_subscription_count() for name, p in self._outputs.items()
        }
        state = {k: int(v) for k, v in self._state().items()}
        status.values = [
            KeyValue(key=k, value=str(v)) for k, v in sorted({**values, **readers, **state}.items())
        ]
        status.hardware_id = self._instance
        self._publisher.publish(DiagnosticArray(status=[status]))


class StopSignals:
    """SIGINT and SIGTERM set :attr:`stopped` instead of tearing the rclpy context down.

    rclpy's own SIGINT handler shuts the context at once, and a callback that
    is publishing at that moment dies with "publisher's context is invalid".
    With this one, the spin loop sees the flag between callbacks, the node is
    destroyed (bags closed) while its context is still valid, and only then is
    rclpy shut down. Use it as a context manager in the main thread, around
    ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.stopped = threading.Event()
        self._previous = {}

    def __enter__(self):
        for number in self.SIGNALS:
            self._previous[number] = signal.signal(number, lambda *_: self.stopped.set())
        return self

    def __exit__(self, *exc):
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        return False


#: Why a node refuses to start when DDS security is requested and cannot be had.
SECURITY_UNAVAILABLE = (
    "DDS security was requested (ROS_SECURITY_ENABLE=true) but could not be set up, and this rig "
    "never runs unsecured instead. The PyPI Fast DDS wheels are built without security "
    "(HAVE_SECURITY 0); SROS2 needs a ROS install whose Fast DDS has it, a keystore "
    "(ROS_SECURITY_KEYSTORE) and an enclave for this node"
)


def security_requested() -> bool:
    return os.environ.get("ROS_SECURITY_ENABLE", "").strip().lower() == "true"


def init_rclpy(args=None, context=None, domain_id=None) -> None:
    """``rclpy.init`` without rclpy's signal handler (see :class:`StopSignals`).

    With security requested, the strategy is forced to ``Enforce``: in rcl's
    default ``Permissive`` mode a node whose enclave is missing runs
    unsecured with only a hint on stderr.

    Raises
    ------
    SmaError
        Security was requested and rcl could not initialise it, or rcl refused the
        command line's ROS arguments.
    """
    if security_requested():
        os.environ["ROS_SECURITY_STRATEGY"] = "Enforce"
    # rcl refuses the command line: a -p it cannot parse, say
    with prefixed("rcl refused to start: ", RCLError, SmaError):
        _unless_security_failed(
            rclpy.init,
            args=args,
            context=context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )


def create_node(node_class, **kwargs):
    """``node_class(**kwargs)``; a node that security keeps from starting raises :class:`SmaError`."""
    return _unless_security_failed(node_class, **kwargs)


def start_node(node_class, args, threads: str):
    """rclpy started with the command line ``args``, then ``node_class`` created; it logs ``threads``.

    ``threads`` is what :func:`~sma_nodes.core.support.environment.limit_blas_threads`
    returned. Raises what :func:`init_rclpy` and :func:`create_node` raise.
    """
    init_rclpy(args)
    node = create_node(node_class)
    node.get_logger().info(threads)
    return node


def _unless_security_failed(function, **kwargs):
    """``function(**kwargs)``; an rcl failure with security requested becomes one :class:`SmaError`."""
    try:
        return function(**kwargs)
    except RCLError as exc:
        if security_requested():
            raise SmaError(f"{SECURITY_UNAVAILABLE} ({exc})") from None
        raise


def run_node(node_class, args=None) -> int:
    """Spin one node until SIGINT/SIGTERM, shutdown or its ``done`` event; exit 0 then.

    A user mistake exits 2 with one line. The executor is the node class's
    ``executor_class`` (default: single-threaded). See :class:`StopSignals`
    for why rclpy's signal handler is off. BLAS runs on one thread unless the
    caller chose otherwise (:func:`~sma_nodes.core.support.environment.limit_blas_threads`);
    the node logs which.
    """
    threads = limit_blas_threads()
    with StopSignals() as signals:
        node = None
        try:
            node = start_node(node_class, args, threads)
            executor = getattr(node_class, "executor_class", SingleThreadedExecutor)()
            executor.add_node(node)
            done = getattr(node, "done", None)
            while (
                rclpy.ok()
                and not signals.stopped.is_set()
                and not (done is not None and done.is_set())
            ):
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        except SmaError as exc:
            return report_user_error(node_class.__name__, exc)
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0
