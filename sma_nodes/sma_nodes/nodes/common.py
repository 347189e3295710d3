"""What every rig node shares: counting rejected messages, and ``main``."""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..core.errors import SmaError

__all__ = ["Rejections", "run_node"]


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
