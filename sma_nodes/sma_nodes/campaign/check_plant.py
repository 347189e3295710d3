"""``sma-rig check-plant``: a running plant checked against the plant contract, clause by clause.

The check plays the controller of one trial: it finds the plant's endpoints, compares their
QoS with the contract (:data:`sma_msgs_py.contract.PLANT_ENDPOINTS`), starts a trial with
``new_trial``, reads its announcements field by field (:data:`~sma_msgs_py.contract.TRIAL_FIELDS`),
answers every sensor sample with a zero command, and checks the sample keys, the stamps against
the announced rate, that the plant waits for each command (lockstep), and that the trial
completes with every sample. It needs the rig's controller stopped: it is the controller.
"""

import contextlib
import threading
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from sma_msgs_py import contract, labels, topics
from sma_msgs_py.convert import MessageError, SampleKey, force_message, read_sensor

from ..core.support.errors import SmaError
from ..nodes.common import checked_rig_id, init_rclpy
from ..nodes.rig_client import wait_until

__all__ = ["CLAUSES", "Clause", "check_plant", "format_clauses"]

#: The clauses, in the order they are checked and printed.
CLAUSES = (
    "endpoints",
    "qos",
    "new_trial reply",
    "announcement",
    "sample keys",
    "rate",
    "lockstep",
    "completion",
)


@dataclass(frozen=True)
class Clause:
    """One clause of the contract and what the plant did with it."""

    name: str
    passed: bool
    reason: str


#: The node name of an endpoint whose node discovery has not told yet.
_UNKNOWN = "_NODE_NAME_UNKNOWN_"
#: How long discovery may take to name a writer that has already answered the plant.
_DISCOVERY_S = 3.0


class _Failed(Exception):
    """A clause failed, and the clauses that depend on it cannot be checked."""


def _qos_words(qos, like=None) -> list:
    """Reliability and durability of ``qos``, those ``like`` sets (not system default) only."""
    like = like or qos
    return [
        getattr(qos, policy).name.lower()
        for policy in ("reliability", "durability")
        if getattr(like, policy).name != "SYSTEM_DEFAULT"
    ]


class _Checker(Node):
    """The controller's side of one trial, recording what the plant sends."""

    def __init__(self, context, rig):
        super().__init__("check_plant", context=context)
        self.rig = rig
        self.lock = threading.Condition()
        self.samples = []  # (monotonic time, JointState) in arrival order
        self.announcements = []  # DiagnosticArray in arrival order
        self.sensor_sub = self.create_subscription(
            JointState, self.name(topics.SENSORS), self._on_sample, topics.STREAM_QOS
        )
        self.trial_sub = self.create_subscription(
            DiagnosticArray, self.name(topics.TRIAL), self._on_trial, topics.EVENT_QOS
        )
        self.command_pub = self.create_publisher(
            JointState, self.name(topics.ACTUATOR), topics.STREAM_QOS
        )
        self.heartbeats = {}  # node name -> its last /diagnostics key-values
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_heartbeat, 10)

    def name(self, topic: str) -> str:
        return topics.in_rig(topic, self.rig)

    def _on_sample(self, msg):
        with self.lock:
            self.samples.append((time.monotonic(), msg))
            self.lock.notify_all()

    def _on_heartbeat(self, msg):
        for status in msg.status:
            self.heartbeats[status.name] = {kv.key: kv.value for kv in status.values}

    def _on_trial(self, msg):
        with self.lock:
            self.announcements.append(msg)
            self.lock.notify_all()

    def wait(self, predicate, timeout):
        """Whether ``predicate()`` (called under the lock) held within ``timeout`` s."""
        with self.lock:
            return self.lock.wait_for(predicate, timeout)


class _Check:
    """The clauses, checked in order against one plant."""

    def __init__(self, node: _Checker, timeout_s: float, hold_s: float):
        self.node = node
        self.timeout_s = timeout_s
        self.hold_s = hold_s
        self.results: dict = {}
        self.plant_node = None
        self.trial_id = None
        self.running = None  # the values of the trial's running announcement

    def run(self) -> list:
        steps = (
            ("endpoints", self.endpoints, "the plant was not found"),
            ("qos", self.qos, None),
            ("new_trial reply", self.reply, "no trial was started"),
            (
                "announcement",
                self.announcement,
                "the announcement gives no samples, dofs, rate_hz or start_ns to check with",
            ),
            ("sample keys", self.loop, "no sample came"),
        )
        blocked = None
        for name, step, blocks in steps:
            if blocked is not None:
                break
            try:
                self.results.setdefault(name, (True, step()))
            except (_Failed, TimeoutError) as exc:  # a wait that timed out fails its clause
                self.results[name] = (False, str(exc))
                # a bad QoS, or an announcement with the loop's fields, leaves the rest checkable
                if not (name == "announcement" and self.running is not None):
                    blocked = blocks
        return [
            Clause(name, *self.results.get(name, (False, f"not checked: {blocked}")))
            for name in CLAUSES
        ]

    # --- endpoints and QoS ---------------------------------------------------------
    def _endpoints(self, endpoint):
        node, name = self.node, self.node.name(endpoint.name)
        if endpoint.role == "writes":
            return node.get_publishers_info_by_topic(name)
        return [
            i for i in node.get_subscriptions_info_by_topic(name) if i.node_name != node.get_name()
        ]

    def endpoints(self):
        node = self.node
        service = node.name(topics.NEW_TRIAL)
        client = node.create_client(Trigger, service)
        required = [e for e in contract.PLANT_ENDPOINTS if e.required and e.qos is not None]

        def found():
            # a writer's node name comes with discovery after the writer itself
            return client.service_is_ready() and all(
                self._endpoints(e) and all(i.node_name != _UNKNOWN for i in self._endpoints(e))
                for e in required
            )

        try:
            wait_until(found, self.timeout_s, "the plant")
        except TimeoutError:
            missing = [node.name(e.name) for e in required if not self._endpoints(e)]
            if not client.service_is_ready():
                missing.append(f"service {service}")
            raise _Failed(f"not found within {self.timeout_s:g} s: {', '.join(missing)}") from None
        finally:
            node.destroy_client(client)
        writers = self._endpoints(contract.PLANT_ENDPOINTS[0])  # the announcements' writer
        if len(writers) != 1:
            raise _Failed(f"{len(writers)} writers of {node.name(topics.TRIAL)}: one plant, please")
        self.plant_node = (writers[0].node_namespace, writers[0].node_name)
        self._alone()
        for e in required:
            types = {i.topic_type for i in self._endpoints(e) if self._plant(i)}
            if types != {e.type}:
                raise _Failed(f"{node.name(e.name)} has type {sorted(types)}, not {e.type}")
        plant = "/".join(part.strip("/") for part in self.plant_node)
        return f"the plant {plant} writes, reads and serves every required name"

    def _other_writers(self) -> list:
        """The writers of the rig's commands other than this check."""
        node = self.node
        return [
            i
            for i in node.get_publishers_info_by_topic(node.name(topics.ACTUATOR))
            if i.node_name != node.get_name()
        ]

    def _alone(self):
        """Raise if another node writes the rig's commands: this check must be its controller."""
        node = self.node
        others = self._other_writers()
        if others:
            other = others[0]
            who = (
                "another node"  # discovery has not told its name yet
                if other.node_name == _UNKNOWN
                else f"{other.node_namespace.rstrip('/')}/{other.node_name}"
            )
            raise SmaError(
                f"{who} writes {node.name(topics.ACTUATOR)}: check-plant plays the controller, "
                "stop that one first"
            )

    def _plant(self, info) -> bool:
        return (info.node_namespace, info.node_name) == self.plant_node

    def qos(self):
        wrong = []
        for e in contract.PLANT_ENDPOINTS:
            if e.qos is None:
                continue
            mine = list(filter(self._plant, self._endpoints(e)))
            if e.required and not mine:
                wrong.append(f"the plant has no endpoint on {self.node.name(e.name)}")
            for info in mine:
                got, wanted = _qos_words(info.qos_profile, e.qos), _qos_words(e.qos)
                if got != wanted:
                    verb = "offers" if e.role == "writes" else "asks for"
                    wrong.append(
                        f"{self.node.name(e.name)} {verb} {'/'.join(got)}, the contract says "
                        f"{'/'.join(wanted)}"
                    )
        if wrong:
            raise _Failed("; ".join(wrong))
        return "reliability and durability of every endpoint as the contract says"

    # --- the trial --------------------------------------------------------------------
    def reply(self):
        node = self.node
        wait_until(
            lambda: (
                node.sensor_sub.get_publisher_count() > 0
                and node.trial_sub.get_publisher_count() > 0
                and node.command_pub.get_subscription_count() > 0
            ),
            self.timeout_s,
            "the plant's endpoints to match",
        )
        self._wait_for_writer_matches()
        self._alone()  # discovered since the endpoints were found
        client = node.create_client(Trigger, node.name(topics.NEW_TRIAL))
        deadline, refusals = time.monotonic() + self.timeout_s, []
        try:
            while True:
                future = client.call_async(Trigger.Request())
                wait_until(future.done, self.timeout_s, "the reply to new_trial")
                response = future.result()
                if response.success:
                    break
                # a plant may refuse until its writers have matched (the contract allows it)
                refusals.append(response.message)
                if time.monotonic() > deadline:
                    raise _Failed(f"new_trial refused for {self.timeout_s:g} s: {refusals[-1]}")
                time.sleep(0.1)
        finally:
            node.destroy_client(client)
        try:
            self.trial_id = contract.TRIAL_FIELDS[1].parse(response.message)
        except ValueError:
            raise _Failed(f"the reply's message {response.message!r} is no trial id") from None
        tried = f" after {len(refusals)} refusal(s) ({refusals[-1]})" if refusals else ""
        return f"success, trial id {self.trial_id}{tried}"

    def _wait_for_writer_matches(self):
        """If the plant's heartbeat counts its writers' readers (the project's plant does), wait
        until they count this check's: what a volatile announcement's delivery depends on is the
        writer's side of the match, which a reader cannot see."""
        node = self.node
        name = "/".join(part.strip("/") for part in self.plant_node if part.strip("/"))
        deadline = time.monotonic() + min(self.timeout_s, 3.0)  # a heartbeat a second, if any
        while name not in node.heartbeats and time.monotonic() < deadline:
            time.sleep(0.05)
        if name not in node.heartbeats:
            return

        def counted():
            beat = node.heartbeats[name]
            return all(
                int(beat.get(f"readers_{output}", 0)) >= node.count_subscribers(node.name(topic))
                for output, topic in (("trial", topics.TRIAL), ("sensors", topics.SENSORS))
            )

        wait_until(counted, self.timeout_s, f"{name}'s heartbeat to count this check's readers")

    def _values_of(self, msg) -> dict | None:
        statuses = [s for s in msg.status if s.name == contract.TRIAL_STATUS]
        return {kv.key: kv.value for kv in statuses[0].values} if len(statuses) == 1 else None

    def _announced(self, state):
        """The key-values of this trial's ``state`` announcement, once it came."""
        for msg in self.node.announcements:
            values = self._values_of(msg)
            if values is not None and values.get("trial") == str(self.trial_id):
                if values.get("state") == state:
                    return values
        return None

    def _field_problems(self, values, state) -> list:
        problems = []
        for f in contract.TRIAL_FIELDS:
            if f.name not in values:
                if f.required:  # a missing layout key declares today's layout
                    problems.append(f"{state}: field {f.name!r} is missing")
                continue
            try:
                f.parse(values[f.name])
            except ValueError as exc:
                problems.append(f"{state}: field {exc}")
        dofs = values.get("dofs", "")
        if dofs.isdigit():  # else its own problem above
            for key, parse in (
                ("sensors", labels.parse_channels),
                ("actuators", labels.parse_actuators),
            ):
                try:
                    parse(values.get(key, ""), int(dofs))
                except ValueError as exc:
                    problems.append(f"{state}: field {key!r}: {exc}")
        if values.get("rig") not in (None, self.node.rig):
            problems.append(f"{state}: rig {values['rig']!r}, the plant runs in /{self.node.rig}")
        known = {f.name for f in contract.TRIAL_FIELDS}
        problems += [f"{state}: unknown field {k!r}" for k in values if k not in known]
        return problems

    def announcement(self):
        node = self.node
        if not node.wait(lambda: self._announced("running") is not None, self.timeout_s):
            raise _Failed(
                f"no running announcement of trial {self.trial_id} within {self.timeout_s:g} s "
                f"of the reply (announcements received: {len(node.announcements)})"
            )
        values = self._announced("running")
        problems = self._field_problems(values, "running")
        usable = {}
        for f in contract.TRIAL_FIELDS:
            try:
                usable[f.name] = f.parse(values[f.name])
            except (KeyError, ValueError):
                pass
        if {"samples", "dofs", "rate_hz", "start_ns"} <= set(usable):
            self.running = usable  # the loop can still be checked
        if problems:
            raise _Failed("; ".join(problems))
        return f"every field present and of its type ({', '.join(values)})"

    def loop(self):
        """Answer every sample; then the keys, rate, lockstep and completion clauses."""
        node, info = self.node, self.running
        samples, dofs = info["samples"], info["dofs"]
        # the layout the plant declared (today's without one); a bad one was reported above
        try:
            channels = labels.parse_channels(info.get("sensors", ""), dofs)
            actuators = labels.parse_actuators(info.get("actuators", ""), dofs)
        except ValueError:
            channels, actuators = (
                labels.every_mass_channels(dofs),
                labels.every_mass_actuators(dofs),
            )
        key_problems, stamps, lockstep = [], [], None

        def received(count):
            return lambda: len(node.samples) >= count

        if not node.wait(received(1), self.timeout_s):
            raise _Failed(f"no sensor sample within {self.timeout_s:g} s of the announcement")
        # lockstep: sample 1 must wait for sample 0's command, however long that takes
        if node.wait(received(2), self.hold_s):
            # another controller may have answered, one that discovery names only a moment
            # after its command reached the plant: give it that moment before blaming the plant
            with contextlib.suppress(TimeoutError):
                wait_until(lambda: bool(self._other_writers()), _DISCOVERY_S, "a controller")
            self._alone()
            gap = node.samples[1][0] - node.samples[0][0]
            lockstep = (
                False,
                f"a second sample came {gap:.3f} s after the first while its command was held "
                f"back for {self.hold_s:g} s",
            )
        answered = 0
        while answered < samples:
            if not node.wait(received(answered + 1), self.timeout_s):
                if lockstep is None:
                    lockstep = (
                        False,
                        f"no sample followed the command for the {answered}th sample within "
                        f"{self.timeout_s:g} s",
                    )
                break
            _, msg = node.samples[answered]
            answered += 1
            try:
                sample = read_sensor(msg, dofs, channels)
            except MessageError as exc:
                key_problems.append(f"sample {answered - 1}: {exc}")
                continue
            expected = SampleKey(node.rig, self.trial_id, answered - 1)
            if sample.key != expected and len(key_problems) < 3:
                key_problems.append(
                    f"sample {answered - 1} in arrival order has key {sample.key.encode()}, "
                    f"expected {expected.encode()}"
                )
            stamps.append(sample.stamp_ns)
            node.command_pub.publish(
                force_message(
                    sample.key, sample.stamp_ns, np.zeros(len(actuators)), dofs, actuators
                )
            )
        completed = node.wait(lambda: self._announced("complete") is not None, self.timeout_s)
        self._alone()  # the trial's answers were this check's alone
        self.results["sample keys"] = (
            (False, "; ".join(key_problems))
            if key_problems
            else (True, f"{answered} samples keyed {contract.SAMPLE_KEY}, indices 0.. in order")
        )
        self.results["rate"] = self._rate(stamps)
        self.results["lockstep"] = lockstep or (
            True,
            f"each sample waited for the command before it (held {self.hold_s:g} s once)",
        )
        self.results["completion"] = self._completion(completed, answered)
        return self.results["sample keys"][1]

    def _rate(self, stamps):
        info = self.running
        period = contract.sample_period_ns(info["rate_hz"])
        if not stamps:
            return (False, "no sample stamps to check")
        if stamps[0] != info["start_ns"]:
            return (
                False,
                f"sample 0 is stamped {stamps[0]} ns, its trial's start_ns {info['start_ns']}",
            )
        steps = np.diff(stamps)
        wrong = np.flatnonzero(steps != period)
        if wrong.size:
            k = int(wrong[0])
            return (
                False,
                f"sample {k + 1} is stamped {int(steps[k])} ns after sample {k}; at rate_hz "
                f"{info['rate_hz']:g} the step is {period} ns",
            )
        return (True, f"stamps start_ns + k x {period} ns ({info['rate_hz']:g} Hz)")

    def _completion(self, completed, answered):
        samples = self.running["samples"]
        if not completed:
            return (
                False,
                f"no complete announcement within {self.timeout_s:g} s of sample {answered}",
            )
        late = self._field_problems(self._announced("complete"), "complete")
        if late:  # the complete announcement's keys belong to the announcement clause
            passed, reason = self.results.get("announcement", (True, ""))
            self.results["announcement"] = (False, "; ".join(([] if passed else [reason]) + late))
        problems = []
        extra = len(self.node.samples) - samples
        if answered != samples or extra > 0:
            problems.append(f"{len(self.node.samples)} samples received, {samples} announced")
        if problems:
            return (False, "; ".join(problems))
        return (True, f"complete after all {samples} samples")


def check_plant(rig: str = topics.DEFAULT_RIG, domain_id=None, timeout_s=30.0, hold_s=1.0) -> list:
    """Check the plant of rig ``rig`` on the current (or given) DDS domain, clause by clause.

    Parameters
    ----------
    rig : str
        The rig id, the plant's namespace.
    domain_id : int, optional
        Default ``$ROS_DOMAIN_ID``.
    timeout_s : float
        How long to wait for the plant, for a reply, an announcement or a sample.
    hold_s : float
        How long the first command is held back, to see that the plant waits for it.

    Returns
    -------
    list of Clause
        One per :data:`CLAUSES`, in that order.

    Raises
    ------
    SmaError
        For a bad rig id, or when another controller writes the rig's commands.
    """
    checked_rig_id(rig)
    context = Context()
    init_rclpy(context=context, domain_id=domain_id)
    node = _Checker(context, rig)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        return _Check(node, timeout_s, hold_s).run()
    finally:
        executor.shutdown()
        spinner.join(timeout=10)
        node.destroy_node()
        context.try_shutdown()


def format_clauses(clauses: list) -> str:
    """One line per clause: ``pass`` or ``FAIL``, its name and the reason."""
    return "\n".join(f"{'pass' if c.passed else 'FAIL'}  {c.name}: {c.reason}" for c in clauses)


def main(args) -> int:
    """``sma-rig check-plant``: print the clauses; 0 if every one passed, else 1."""
    if args.timeout_s <= 0 or args.hold_s <= 0:
        raise SmaError("--timeout-s and --hold-s must be positive")
    clauses = check_plant(args.rig, timeout_s=args.timeout_s, hold_s=args.hold_s)
    print(format_clauses(clauses))
    failed = [c.name for c in clauses if not c.passed]
    print(
        f"{len(clauses) - len(failed)} of {len(clauses)} clauses pass"
        + (f"; failed: {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0
