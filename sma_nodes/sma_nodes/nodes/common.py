"""What every rig node shares: counting rejected messages, and ``main``."""

import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..core.errors import SmaError

__all__ = ["Rejections", "Diagnostics", "steady_timer", "run_node"]


class Rejections:
    """Counts rejected messages per kind and logs each kind once, not once per message."""

    def __init__(self, logger, what: str):
        self._logger = logger
        self._what = what
        self.counts = {}

    def __call__(self, kind: str, reason: str) -> None:
        if kind not in self.counts:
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

    ``counters()`` returns ``{name: int}``; WARN while any is non-zero. The
    status also says how many of ``inputs`` (subscriptions) no publisher is
    matched with yet. The timer runs on the steady clock, so it ticks even
    when sim time stands still.
    """

    def __init__(self, node, counters, inputs=(), outputs=()):
        self._node = node
        self._counters = counters
        self._inputs = list(inputs)
        self._outputs = dict(outputs)  # name -> publisher
        self._publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        steady_timer(node, 1.0, self.publish)

    def publish(self) -> None:
        values = {k: int(v) for k, v in self._counters().items()}
        # subscriptions no publisher is matched with yet (the node is still being discovered)
        values["unmatched_inputs"] = sum(s.get_publisher_count() == 0 for s in self._inputs)
        level = DiagnosticStatus.WARN if any(values.values()) else DiagnosticStatus.OK
        status = DiagnosticStatus(level=level, name=f"rig/{self._node.get_name()}", message=f"{sum(values.values())} fault(s) counted")
        # readers matched at this node's writers: what a driver must wait for before publishing matters
        readers = {f"readers_{name}": p.get_subscription_count() for name, p in self._outputs.items()}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted({**values, **readers}.items())]
        self._publisher.publish(DiagnosticArray(status=[status]))


def run_node(node_class, args=None) -> int:
    """Spin one node until Ctrl-C, shutdown or its ``done`` event; a user mistake exits 2 with one line.

    The executor is the node class's ``executor_class`` (default: single-threaded).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        executor = getattr(node_class, "executor_class", SingleThreadedExecutor)()
        executor.add_node(node)
        done = getattr(node, "done", None)
        while rclpy.ok() and not (done is not None and done.is_set()):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SmaError as exc:
        print(f"{node_class.__name__}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
