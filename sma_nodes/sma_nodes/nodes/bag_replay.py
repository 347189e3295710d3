"""``bag_replay``: republish a rig bag with its recorded QoS, with ``ros2 bag play``'s controls.

    ros2 run sma_nodes bag_replay --ros-args -p bag:=DIR -p rate:=R

``rate`` scales the recorded timing (2.0: twice as fast; 0: as fast as the
readers acknowledge) and may be changed while playing. With
``wait_for_all_acked_ms`` >= 0 (the default, 0: wait forever) every topic's
unacknowledged messages are bounded by what its writer can resend, and the
replay waits for its readers' acknowledgements at the end, so no reliable
reader misses a message (see :mod:`sma_nodes.bag.playback` for the window and
its limit). ``wait_for_subscribers`` holds the replay until the rig's data
topics (sensors, excitation, trial announcements, of whichever rig the bag
recorded) have that many subscribers each. Services ``~/pause``, ``~/resume``, ``~/toggle_paused`` and
``~/play_next`` (``std_srvs/Trigger``) control playback; progress goes to
stderr once a second. The node exits when the replay is done.
"""

import math
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from sma_msgs_py import topics as rig_topics

from ..bag import open_bag
from ..bag.playback import (
    AckWindow,
    Timeline,
    ack_window,
    plan_playback,
    progress_line,
    replay_profile,
)
from ..bag.reader import message_class
from ..core.support.errors import SmaError
from .common import Diagnostics, run_node
from .parameters import declare_own

__all__ = ["BagReplay", "qos_from_bag", "main"]

_DATA_TOPICS = (
    rig_topics.SENSORS,
    rig_topics.ACCELERATIONS,
    rig_topics.EXCITATION,
    rig_topics.TRIAL,
)
_HISTORY = {
    "keep_last": HistoryPolicy.KEEP_LAST,
    "keep_all": HistoryPolicy.KEEP_ALL,
    "system_default": HistoryPolicy.SYSTEM_DEFAULT,
}
_RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
    "system_default": ReliabilityPolicy.SYSTEM_DEFAULT,
}
_DURABILITY = {
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
    "system_default": DurabilityPolicy.SYSTEM_DEFAULT,
}
_STALL_WARNING_S = 10.0  # waiting forever: say so once after this long
_PROGRESS_PERIOD_S = 1.0

# name -> (default, description, changeable while playing)
_PARAMETERS = {
    "bag": ("", "bag directory to replay", False),
    "rate": (1.0, "time scale of the replay; 0: as fast as possible", True),
    "topics": ([""], "topics to replay; [''] for all", False),
    "exclude_topics": ([""], "topics not to replay", False),
    "remap": ([""], "from:=to topic remaps", False),
    "trial": (-1, "index of the one trial file to replay; -1: all", False),
    "start_offset": (0.0, "s into the bag (or trial) to start at", False),
    "playback_duration": (0.0, "s of bag time to play; 0: to the end", False),
    "delay": (0.0, "s to wait before each pass", False),
    "start_paused": (False, "start paused (~/resume, ~/play_next)", False),
    "loop": (False, "start over at the end", False),
    "clock": (0.0, "Hz: publish /clock from bag time, not the recorded /clock; 0: off", False),
    "wait_for_subscribers": (
        0,
        "wait until the sensor, excitation and trial topics have this many subscribers",
        False,
    ),
    "wait_for_all_acked_ms": (0, "acknowledgement pacing: -1 off, 0 wait forever, N ms", False),
}
_NUMBERS = ("rate", "start_offset", "playback_duration", "delay", "clock")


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
        declare_own(
            self,
            {name: (default, doc) for name, (default, doc, _) in _PARAMETERS.items()},
            read_only={name for name, (_, _, changeable) in _PARAMETERS.items() if not changeable},
            dynamic_typing=_NUMBERS,
        )
        value = {name: self._value(name) for name in _PARAMETERS}
        if not value["bag"]:
            raise SmaError("bag_replay needs the parameter bag:=DIR")
        if value["rate"] < 0 or value["delay"] < 0:
            raise SmaError(f"rate and delay must be >= 0, got {value['rate']} and {value['delay']}")
        if value["wait_for_all_acked_ms"] < -1:
            raise SmaError(
                "wait_for_all_acked_ms must be -1 (off), 0 (forever) or N ms, "
                f"got {value['wait_for_all_acked_ms']}"
            )
        self.bag = open_bag(value["bag"])
        self.plan = plan_playback(
            self.bag,
            value["topics"],
            value["exclude_topics"],
            value["remap"],
            value["trial"],
            value["start_offset"],
            value["playback_duration"],
            value["clock"],
        )
        self.topics = list(self.plan.topics)
        self.ack_timeout_ms = value["wait_for_all_acked_ms"]
        self.delay = value["delay"]
        self.clock_hz = value["clock"]
        pacing = self.ack_timeout_ms >= 0
        recorded = {t: (self.bag.topics[t].qos or [None])[0] for t in self.topics}
        profiles = {
            t: replay_profile(recorded[t], self.plan.counts[t], pacing) for t in self.topics
        }
        self.publishers_ = {
            t: self.create_publisher(
                message_class(self.bag.topics[t].type),
                self.plan.names[t],
                qos_from_bag([profiles[t]] if profiles[t] else []),
            )
            for t in self.topics
        }
        self.window = AckWindow(
            {t: ack_window(profiles[t]) if pacing else None for t in self.topics}
        )
        self.clock_publisher = (
            self.create_publisher(Clock, rig_topics.CLOCK, rig_topics.CLOCK_QOS)
            if self.clock_hz > 0
            else None
        )
        self.timeline = Timeline(value["rate"], paused=value["start_paused"])
        self.published = 0
        self._steps = 0  # play_next requests not yet served
        self._wake = threading.Condition()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        for name, handler in (
            ("pause", self._pause),
            ("resume", self._resume),
            ("toggle_paused", self._toggle),
            ("play_next", self._play_next),
        ):
            self.create_service(Trigger, f"~/{name}", handler)
        Diagnostics(
            self,
            lambda: {"unacknowledged": self.window.total_unacknowledged},
            outputs=self.publishers_,
        )
        self.done = threading.Event()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._replay, daemon=True)
        self._thread.start()

    def _value(self, name):
        value = self.get_parameter(name).value
        if name in _NUMBERS:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SmaError(f"parameter {name} must be a number, got {value!r}")
            return float(value)
        return value

    # -- controls (executor thread) --

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for p in parameters:
            if p.name != "rate":
                continue
            number = isinstance(p.value, (int, float)) and not isinstance(p.value, bool)
            if not number or not 0 <= p.value < math.inf:
                reason = f"rate must be a finite number >= 0, got {p.value!r}"
                return SetParametersResult(successful=False, reason=reason)
            with self._wake:
                self.timeline.set_rate(float(p.value), time.monotonic())
                self._wake.notify_all()
        return SetParametersResult(successful=True)

    def _set_paused(self, paused: bool, response):
        with self._wake:
            changed = self.timeline.paused != paused
            self.timeline.set_paused(paused, time.monotonic())
            self._wake.notify_all()
        response.success = True
        response.message = ("paused" if paused else "playing") + ("" if changed else " already")
        return response

    def _pause(self, request, response):
        return self._set_paused(True, response)

    def _resume(self, request, response):
        return self._set_paused(False, response)

    def _toggle(self, request, response):
        return self._set_paused(not self.timeline.paused, response)

    def _play_next(self, request, response):
        with self._wake:
            if not self.timeline.paused or self.done.is_set():
                response.success, response.message = False, "play_next works while paused only"
                return response
            served = self.published
            self._steps += 1
            self._wake.notify_all()
            played = self._wake.wait_for(
                lambda: self.published > served or self.done.is_set(), timeout=5.0
            )
            self._steps = 0
        response.success = played and self.published > served
        response.message = (
            f"{self.published} messages played" if response.success else "no message played"
        )
        return response

    # -- replay (its own thread) --

    def _ok(self) -> bool:
        return rclpy.ok(context=self.context) and not self._stopping.is_set()

    def destroy_node(self):
        # the replay thread stops publishing before its publishers go (SIGINT/SIGTERM, see run_node)
        self._stopping.set()
        self._thread.join(timeout=5.0)
        return super().destroy_node()

    def _publish(self, publisher, data) -> bool:
        # Ctrl-C shuts the context under this thread: stop quietly instead of raising
        try:
            publisher.publish(data)
            return True
        except Exception:
            if self._ok():
                raise
            return False

    def _wait_for_subscribers(self):
        wanted = self.get_parameter("wait_for_subscribers").value
        while wanted > 0 and self._ok():
            if all(
                p.get_subscription_count() >= wanted
                for t, p in self.publishers_.items()
                if rig_topics.default_name(t) in _DATA_TOPICS  # any rig's: /rig1/sensors too
            ):
                return
            time.sleep(0.01)

    def _tick_clock(self, now: float) -> float:
        """Publish /clock if a tick is due; the wall time of the next tick (inf without a clock)."""
        if self.clock_publisher is None:
            return math.inf
        if now >= self._next_tick:
            stamp = self.timeline.bag_time_ns(now)
            if self.plan.end_ns is not None:
                stamp = min(stamp, self.plan.end_ns)
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp, 1_000_000_000)
            self._publish(self.clock_publisher, msg)
            self._next_tick = max(self._next_tick + 1.0 / self.clock_hz, now)
        return self._next_tick

    def _sleep(self, seconds: float):
        deadline = time.monotonic() + seconds
        while self._ok() and (now := time.monotonic()) < deadline:
            with self._wake:
                self._wake.wait(min(deadline, self._tick_clock(now)) - now)

    def _wait_until_due(self, log_time_ns: int) -> bool:
        """Sleep until the message is due (paused: until resumed or stepped); False on shutdown."""
        with self._wake:
            while self._ok():
                now = time.monotonic()
                tick = self._tick_clock(now)
                if self.timeline.paused and self._steps:
                    self._steps -= 1
                    return True
                due = self.timeline.due(log_time_ns)
                if now >= due:
                    return True
                self._wake.wait(min(due, tick, now + 0.2) - now)
        return False

    def _await_acks(self, topics):
        """Wait until every reader of ``topics`` acknowledged all; warn once per topic if slow.

        The topics are polled in turn, so their writers' heartbeats overlap.
        """
        start, waiting = time.monotonic(), list(topics)
        deadline = math.inf if self.ack_timeout_ms == 0 else start + self.ack_timeout_ms / 1000
        slice_s = 0.2 if len(waiting) == 1 else 0.005
        while waiting and self._ok():
            for topic in list(waiting):
                if self.publishers_[topic].wait_for_all_acked(Duration(seconds=slice_s)):
                    self.window.acked(topic)
                    waiting.remove(topic)
            now = time.monotonic()
            for topic in waiting:
                if now >= deadline:
                    warning = self.window.give_up(topic, self.ack_timeout_ms)
                elif now - start >= _STALL_WARNING_S:
                    warning = self.window.stalled(topic, now - start)
                else:
                    warning = None
                if warning:
                    self.get_logger().warning(warning)
            if now >= deadline:
                return

    def _progress(self, now: float, final: bool = False):
        if final or now >= self._next_progress:
            rate = self._pass_published / max(now - self._pass_start, 1e-9)
            bag_time_s = (self.timeline.bag_time_ns(now) - self.plan.origin_ns) / 1e9
            print(
                progress_line(self._pass_published, self.plan.total, bag_time_s, rate),
                file=sys.stderr,
                flush=True,
            )
            self._next_progress = now + _PROGRESS_PERIOD_S

    def _play_pass(self) -> bool:
        """One pass over the plan; False if stopped by shutdown."""
        now = time.monotonic()
        self._pass_start, self._pass_published = now, 0
        self._next_progress = now + _PROGRESS_PERIOD_S
        with self._wake:
            self.timeline.start(self.plan.origin_ns, now)
        for message in self.bag.messages(topics=self.topics, trials=self.plan.trial_ids):
            if message.log_time_ns < self.plan.origin_ns:
                continue
            in_window = self.plan.includes(message.log_time_ns)
            if not in_window or not self._wait_until_due(message.log_time_ns):
                break
            if self.window.full(message.topic):
                self._await_acks([message.topic])
            if not self._publish(self.publishers_[message.topic], bytes(message.data)):
                return False
            self.window.published(message.topic)
            with self._wake:
                now = time.monotonic()
                self.timeline.played(message.log_time_ns, now)
                self.published += 1
                self._wake.notify_all()
            self._pass_published += 1
            self._progress(now)
        self._await_acks(self.window.waiting())
        self._progress(time.monotonic(), final=True)
        return self._ok()

    def _replay(self):
        try:
            self._next_tick = time.monotonic()
            self._wait_for_subscribers()
            while self._ok():
                self._sleep(self.delay)
                if not self._play_pass() or not self.get_parameter("loop").value:
                    break
            lost = {t: n for t, n in self.window.unacknowledged.items() if n}
            self.get_logger().info(
                f"replayed {self.published} messages of {len(self.topics)} "
                "topics" + (f"; not acknowledged: {lost}" if lost else "")
            )
        except Exception as exc:  # a corrupt chunk found mid-replay: say so and stop
            if self._ok():  # not a publisher or context gone under Ctrl-C
                self.get_logger().error(f"replay stopped: {exc}")
        finally:
            self.done.set()
            with self._wake:
                self._wake.notify_all()


def main(args=None):
    return run_node(BagReplay, args)


if __name__ == "__main__":
    sys.exit(main())
