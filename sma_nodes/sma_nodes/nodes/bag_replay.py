"""``bag_replay``: republish a rig bag with its recorded QoS, ``/clock`` included.

    ros2 run sma_nodes bag_replay --ros-args -p bag:=DIR -p rate:=R

``rate`` scales the recorded timing (2.0: twice as fast); 0 publishes as fast
as DDS allows. ``topics`` selects topics (all by default), ``loop`` repeats,
``wait_for_subscribers`` holds the replay until the rig's data topics
(sensors, excitation, trial announcements) have that many subscribers each,
so an identifier started with the replay misses nothing.
The node exits when the replay is done.
"""

import sys
import threading
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor
from ..bag.reader import message_class

from sma_msgs_py import topics as rig_topics

from ..bag import open_bag
from ..core.errors import SmaError
from .common import run_node

__all__ = ["BagReplay", "qos_from_bag", "main"]

_DATA_TOPICS = (rig_topics.SENSORS, rig_topics.EXCITATION, rig_topics.TRIAL)
_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL, "system_default": HistoryPolicy.SYSTEM_DEFAULT}
_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT, "system_default": ReliabilityPolicy.SYSTEM_DEFAULT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL, "system_default": DurabilityPolicy.SYSTEM_DEFAULT}


def qos_from_bag(profiles) -> QoSProfile:
    """The rclpy profile of a topic's first recorded ``offered_qos_profiles`` entry."""
    if not profiles:
        return QoSProfile(depth=10)
    p = profiles[0]
    history = _HISTORY.get(p.get("history"), HistoryPolicy.KEEP_LAST)
    depth = int(p.get("depth") or 0) if history != HistoryPolicy.KEEP_ALL else 0
    return QoSProfile(
        history=history,
        depth=max(depth, 1) if history == HistoryPolicy.KEEP_LAST else depth,
        reliability=_RELIABILITY.get(p.get("reliability"), ReliabilityPolicy.RELIABLE),
        durability=_DURABILITY.get(p.get("durability"), DurabilityPolicy.VOLATILE),
    )


class BagReplay(Node):
    """Publishes a bag's messages in log-time order on a thread of its own."""

    def __init__(self, **kwargs):
        super().__init__("bag_replay", **kwargs)
        params = {
            "bag": ("", "bag directory to replay"),
            "rate": (1.0, "time scale of the replay; 0: as fast as possible"),
            "topics": ([""], "topics to replay; [''] for all"),
            "loop": (False, "start over at the end"),
            "wait_for_subscribers": (0, "wait until the sensor, excitation and trial topics have this many subscribers"),
        }
        for name, (default, doc) in params.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc, read_only=True))
        path = self.get_parameter("bag").value
        if not path:
            raise SmaError("bag_replay needs the parameter bag:=DIR")
        self.rate = float(self.get_parameter("rate").value)
        if self.rate < 0:
            raise SmaError(f"rate must be >= 0, got {self.rate}")
        self.bag = open_bag(path)
        selected = [t for t in self.get_parameter("topics").value if t]
        unknown = sorted(set(selected) - set(self.bag.topics))
        if unknown:
            raise SmaError(f"{path}: no topic {unknown[0]!r} in the bag (it has {', '.join(self.bag.topics)})")
        self.topics = selected or list(self.bag.topics)
        self.publishers_ = {
            name: self.create_publisher(message_class(self.bag.topics[name].type), name, qos_from_bag(self.bag.topics[name].qos))
            for name in self.topics
        }
        self.published = 0
        self.done = threading.Event()
        self._thread = threading.Thread(target=self._replay, daemon=True)
        self._thread.start()

    def _wait_for_subscribers(self):
        wanted = self.get_parameter("wait_for_subscribers").value
        while wanted > 0 and rclpy.ok(context=self.context):
            if all(p.get_subscription_count() >= wanted for t, p in self.publishers_.items() if t in _DATA_TOPICS):
                return
            time.sleep(0.01)

    def _replay(self):
        try:
            self._wait_for_subscribers()
            while rclpy.ok(context=self.context):
                start_wall, start_log = time.monotonic(), None
                for message in self.bag.messages(topics=self.topics):
                    if self.rate > 0:
                        start_log = message.log_time_ns if start_log is None else start_log
                        delay = start_wall + (message.log_time_ns - start_log) / 1e9 / self.rate - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                    if not rclpy.ok(context=self.context):
                        return
                    self.publishers_[message.topic].publish(bytes(message.data))
                    self.published += 1
                if not self.get_parameter("loop").value:
                    break
            self.get_logger().info(f"replayed {self.published} messages of {len(self.topics)} topics")
        except Exception as exc:  # a corrupt chunk found mid-replay: say so and stop
            self.get_logger().error(f"replay stopped: {exc}")
        finally:
            self.done.set()


def main(args=None):
    return run_node(BagReplay, args)


if __name__ == "__main__":
    sys.exit(main())
