"""Benchmark of the node graph as separate processes (prints, asserts nothing).

    .venv/bin/python benchmarks/graph_lockstep.py [--samples N] [--realtime-samples N]
                                                  [--pingpong-rounds N] [--skip-realtime]

1. A bare two-process rclpy ping-pong: a 3-joint ``JointState`` (the size of
   a sensor sample) each way, reliable keep-all QoS like the rig's streams;
   the pong side is this script started with ``--pong <executor>``. Round
   trips/s over ``--pingpong-rounds``, with rclpy's ``SingleThreadedExecutor``
   and with its ``EventsExecutor`` on both sides, before and after the graph
   runs (the machine is shared): the best is the machine's DDS round-trip
   limit for rclpy, the denominator of the ratios.
2. The lockstep closed loop through the graph: the colcon-installed
   ``plant_simulator`` and ``sma_controller`` as two processes, position
   feedback with ``F = -0.5 K`` (the paper's 3-DOF chain), one trial of
   ``--samples`` samples. Samples/s from the trial's first sensor message to
   the plant's ``complete`` announcement on ``/rig/trial``, both as seen by a
   probe node in this process; then the same with the ``identifier`` process
   running as a third (it subscribes to the sensor and excitation streams).
   Each is also given as a fraction of the ping-pong limit.
   For each, every node process's CPU time per sample (user + system, from
   ``/proc``) over the timed trial.
3. A recorded graph campaign (``sma-rig campaign --graph``'s driver, the
   identifier recording bags): the paper's setup with ``--campaign-trials``
   trials of ``--campaign-samples`` samples per population, all 7
   populations. Samples/s over the whole run and between the first and the
   last trial's completion, and each node's CPU time per sample.
4. Realtime mode (``mode:=realtime``, 5 Hz): ``--realtime-samples`` samples
   with all three processes; the median and p99 of ``|period - 200 ms|`` of
   the sensor messages' arrival wall times at the probe, and the spacing of
   the plant's sim-time stamps.

Every phase waits on matched publishers/subscribers (and a short warm-up
trial that proves the loop is connected), never on fixed sleeps. The graph
runs on a ROS domain of its own (ping-pong 201..228 from the pid, the graph
the next two; ``--domain`` to choose), discovery limited to this host.
"""

import os
import sys
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; conflicts with the range

_REPO = Path(__file__).resolve().parents[1]
import argparse  # noqa: E402
import importlib  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from provenance import recorded  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from recording_overhead import cpu_seconds  # noqa: E402  (this script's directory)
from sensor_msgs.msg import JointState  # noqa: E402

from sma_msgs_py import topics  # noqa: E402
from sma_msgs_py.convert import MessageError, SampleKey, read_sensor, read_trial, sensor_message  # noqa: E402
from sma_nodes.campaign.driver import GraphCampaign  # noqa: E402
from sma_nodes.campaign.launcher import dead_report, start_node, write_params_file  # noqa: E402
from sma_nodes.core.dynamics.structure import chain_structure  # noqa: E402
from sma_nodes.core.experiment.config import load_config  # noqa: E402
from sma_nodes.nodes.rig_client import RigClient, wait_until  # noqa: E402

PARAMS = _REPO / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
PAPER = _REPO / "sma_nodes" / "sma_nodes" / "config" / "paper.yaml"


def _position_gain(config_path) -> list:
    """``F = -0.5 K`` of the config's nominal chain: it halves the stiffness, a stable position loop."""
    s = load_config(config_path).structure
    K = chain_structure(s.mass, s.stiffness, s.damping_alpha, s.damping_beta, dofs=s.dofs).K
    return (-0.5 * K).ravel().tolist()


PING, PONG = "/bench/ping", "/bench/pong"
WARMUP_SAMPLES = 300
WARMUP_ROUNDS = 200
ROSOUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def child_env(domain):
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


EXECUTORS = {"single": SingleThreadedExecutor, "events": EventsExecutor}


def _spin_until(executor, stop):
    """``spin_once`` in a loop, as the rig's ``run_node`` does (``EventsExecutor.spin()`` misses
    messages from other processes in rclpy 7.1.6; its ``spin_once`` does not)."""
    while not stop():
        executor.spin_once(timeout_sec=0.1)


class Spinner:
    """A context on one domain with an executor spinning in a background thread."""

    def __init__(self, domain, executor="single"):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.kind = executor
        self.executor = EXECUTORS[executor](context=self.context)
        self.nodes = []
        self._stop = threading.Event()
        self._thread = None

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        if self._thread is None:
            self._thread = threading.Thread(
                target=_spin_until, args=(self.executor, self._stop.is_set), daemon=True
            )
            self._thread.start()
        return node

    def close(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        if (
            self.kind == "single"
        ):  # EventsExecutor.shutdown() can hang; the context's shutdown ends it
            self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def node_executors():
    """The executor each rig node class spins with (``executor_class``, else single-threaded)."""
    names = {}
    for name, module, cls in (
        ("plant_simulator", "plant_simulator", "PlantSimulator"),
        ("sma_controller", "sma_controller", "SmaController"),
        ("identifier", "identifier_node", "Identifier"),
    ):
        try:
            node_class = getattr(importlib.import_module(f"sma_nodes.nodes.{module}"), cls)
            names[name] = getattr(
                getattr(node_class, "executor_class", SingleThreadedExecutor), "__name__", "?"
            )
        except (
            Exception
        ) as exc:  # a benchmark reports, it does not fail on a node module being edited
            names[name] = f"unknown ({type(exc).__name__})"
    return names


# --- 1. ping-pong -------------------------------------------------------------------


def pong_main(executor_kind):
    """The pong process: echo every ping back, once its own publisher is matched."""
    rclpy.init()
    node = Node("bench_pong")
    try:
        publisher = node.create_publisher(JointState, PONG, topics.STREAM_QOS)
        # subscribe only once the reply path is matched, so the first ping's reply cannot be lost
        wait_until(
            lambda: publisher.get_subscription_count() >= 1,
            60,
            "the ping side to subscribe to the pongs",
        )
        node.create_subscription(JointState, PING, publisher.publish, topics.STREAM_QOS)
        executor = EXECUTORS[executor_kind]()
        executor.add_node(node)
        _spin_until(executor, lambda: not rclpy.ok())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class Pinger(Node):
    """Publishes the next ping from the callback of the previous pong, like the lockstep loop."""

    def __init__(self, context):
        super().__init__("bench_ping", context=context)
        self.message = sensor_message(SampleKey("bench", 1, 0), 0, np.arange(6.0))
        self.publisher = self.create_publisher(JointState, PING, topics.STREAM_QOS)
        self.subscription = self.create_subscription(
            JointState, PONG, self._on_pong, topics.STREAM_QOS
        )
        self.remaining = 0
        self.done = threading.Event()
        self.end = None

    def _on_pong(self, msg):
        self.remaining -= 1
        if self.remaining > 0:
            self.publisher.publish(self.message)
        else:
            self.end = time.perf_counter()
            self.done.set()

    def run(self, rounds, timeout):
        self.done.clear()
        self.remaining = rounds
        start = time.perf_counter()
        self.publisher.publish(self.message)
        if not self.done.wait(timeout):
            raise TimeoutError(
                f"ping-pong: {self.remaining} of {rounds} round trips still outstanding after {timeout} s"
            )
        return self.end - start


def pingpong(domain, rounds, workdir, executor):
    log = open(workdir / f"pong-{executor}.log", "a")
    pong = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--pong", executor],
        env=child_env(domain),
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
    )
    spinner = None
    try:
        spinner = Spinner(domain, executor)
        pinger = spinner.add(Pinger(spinner.context))
        wait_until(
            lambda: (
                pong.poll() is None
                and pinger.publisher.get_subscription_count() >= 1
                and pinger.subscription.get_publisher_count() >= 1
            ),
            60,
            "the pong process to match",
        )
        pinger.run(WARMUP_ROUNDS, 60)
        return pinger.run(rounds, 60 + rounds / 100)
    finally:
        if pong.poll() is None:
            pong.send_signal(signal.SIGINT)
            try:
                pong.wait(10)
            except subprocess.TimeoutExpired:
                pong.kill()
                pong.wait()
        if spinner is not None:
            spinner.close()
        log.close()


# --- 2./3. the node graph -------------------------------------------------------------


class Probe(RigClient):
    """Watches trial announcements, /rosout and (when asked) the sensor stream; drives the plant
    through :class:`~sma_nodes.nodes.rig_client.RigClient`'s services and parameters."""

    def __init__(self, context, rig_id):
        super().__init__(context, name="bench_probe", rig=rig_id)
        self.rig_id = rig_id
        self._lock = threading.Lock()
        self.announcements = {}  # (trial, state) -> (perf_counter, TrialInfo)
        self.logs = []  # (perf_counter, logger name, text)
        self.sensors = []  # (perf_counter, msg), while recording every sample
        self.first_sample = {}  # frame_id of a sample 0 -> perf_counter
        self.record_all = False
        self._changed = threading.Condition(self._lock)
        self.create_subscription(DiagnosticArray, topics.TRIAL, self._on_trial, topics.EVENT_QOS)
        self.create_subscription(Log, "/rosout", self._on_log, ROSOUT_QOS)
        self.sensor_subscription = None

    def _on_trial(self, msg):
        now = time.perf_counter()
        try:
            info = read_trial(msg)
        except MessageError:
            return
        if info.rig == self.rig_id:
            with self._changed:
                self.announcements.setdefault((info.trial, info.state), (now, info))
                self._changed.notify_all()

    def _on_log(self, msg):
        with self._changed:
            self.logs.append((time.perf_counter(), msg.name, msg.msg))
            self._changed.notify_all()

    def _on_sensor(self, msg):
        now = time.perf_counter()
        if self.record_all:
            self.sensors.append((now, msg))
        elif msg.header.frame_id.endswith("/0"):
            self.first_sample.setdefault(msg.header.frame_id, now)

    def subscribe_sensors(self, record_all):
        self.record_all = record_all
        self.sensors = []
        self.sensor_subscription = self.create_subscription(
            JointState, topics.SENSORS, self._on_sensor, topics.STREAM_QOS
        )
        wait_until(
            lambda: self.sensor_subscription.get_publisher_count() >= 1,
            30,
            "the probe's sensor subscription to match the plant",
        )

    def unsubscribe_sensors(self):
        if self.sensor_subscription is not None:
            self.destroy_subscription(self.sensor_subscription)
            self.sensor_subscription = None

    def wait_for(self, predicate, timeout, what):
        """Wait, under the probe's lock, until ``predicate()`` returns something other than None."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while (result := predicate()) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
                self._changed.wait(left)
        return result

    def log_line(self, logger, needles, timeout, after=0.0):
        """The first line node ``logger`` of the rig logged at or after ``after`` holding every one
        of ``needles``."""
        qualified = (
            f"{self.rig_id}.{logger}"  # /rosout names a node in namespace /rig "rig.identifier"
        )

        def find():
            for t, name, text in self.logs:
                if t >= after and name == qualified and all(n in text for n in needles):
                    return t, text
            return None

        return self.wait_for(find, timeout, f"{logger} to log {' and '.join(map(repr, needles))}")

    def set_remote(self, node_name, **values):
        result = super().set_remote(node_name, **values)
        if not result.successful:
            raise RuntimeError(f"setting {values} on {node_name} refused: {result.reason}")

    def new_trial(self):
        response = self.call(topics.NEW_TRIAL)
        if not response.success:
            raise RuntimeError(f"new_trial refused: {response.message}")
        return int(response.message)


class Graph:
    """The rig's node processes on one domain, plus the probe in this process."""

    def __init__(self, domain, workdir, warmup_samples):
        self.domain = domain
        self.workdir = workdir
        self.rig_id = topics.DEFAULT_RIG
        self.overrides = write_params_file(
            workdir / "overrides.yaml",
            {"trial.samples": warmup_samples},
            {
                "plant_simulator": {"mode": "lockstep"},
                "sma_controller": {"mode": "position", "gain": _position_gain(PAPER)},
            },
        )
        self.processes = {}
        self.logs = {}
        self.spinner = Spinner(domain)
        self.probe = self.spinner.add(Probe(self.spinner.context, self.rig_id))

    def start(self, name):
        self.logs[name] = open(self.workdir / f"{name}.log", "w")
        self.processes[name] = start_node(
            name, (PARAMS, self.overrides), env=child_env(self.domain), log=self.logs[name]
        )

    def alive(self):
        dead = dead_report(self.processes.values())
        if dead is not None:
            raise RuntimeError(dead)
        return True

    def wait_graph(self, sensor_readers, excitation_readers):
        p = self.probe
        own = 1 if p.sensor_subscription is not None else 0
        checks = [
            (lambda: p.count_publishers(topics.SENSORS) >= 1, "the plant to publish the sensors"),
            (
                lambda: p.count_subscribers(topics.ACTUATOR) >= 1,
                "the plant to subscribe to the commands",
            ),
            (
                lambda: p.count_publishers(topics.ACTUATOR) >= 1,
                "the controller to publish the commands",
            ),
            (
                lambda: p.count_subscribers(topics.SENSORS) >= sensor_readers + own,
                f"{sensor_readers} node(s) to subscribe to the sensors",
            ),
            (
                lambda: p.count_subscribers(topics.EXCITATION) >= excitation_readers,
                f"{excitation_readers} node(s) to subscribe to the excitation",
            ),
        ]
        for predicate, what in checks:
            wait_until(lambda predicate=predicate: self.alive() and predicate(), 60, what)

    def trial(self, samples, timeout, retries=3):
        """Run one trial of ``samples``; (trial id, first-sample time, complete time).

        A first sample lost before the plant's writer has matched the
        controller's reader (the ROS graph shows endpoints before DDS has
        matched them) stalls the loop; the plant then aborts the trial (its
        command watchdog) or it times out here, and another trial is started.
        """
        self.probe.set_remote("plant_simulator", **{"trial.samples": samples})
        for attempt in range(retries):
            self.probe.subscribe_sensors(record_all=False)
            try:
                trial = self.probe.new_trial()
                key = f"{self.rig_id}/{trial}/0"
                wait_until(
                    lambda key=key: self.alive() and key in self.probe.first_sample,
                    30,
                    f"sample 0 of trial {trial}",
                )
            finally:
                self.probe.unsubscribe_sensors()  # the probe must not load the loop it measures
            first = self.probe.first_sample[key]
            try:
                end, info = self.probe.wait_for(
                    lambda trial=trial: (
                        self.probe.announcements.get((trial, "complete"))
                        or self.probe.announcements.get((trial, "aborted"))
                    ),
                    timeout,
                    f"trial {trial} to end",
                )
            except TimeoutError:
                if attempt == retries - 1:
                    raise
                print(
                    f"  (trial {trial} of {samples} samples stalled; starting another)", flush=True
                )
                continue
            if info.state == "complete":
                return trial, first, end
            if attempt == retries - 1:
                raise RuntimeError(f"trial {trial} aborted: {info.note}")
            print(
                f"  (trial {trial} of {samples} samples aborted by the plant: {info.note}; starting another)",
                flush=True,
            )

    def warm_up_identifier(self, attempts=4):
        """Warm-up trials until the identifier identifies one: proof that it receives every sample.

        The ROS graph can show its subscriptions before DDS has matched them
        with the plant's writer; it then misses the first samples of the
        next trial (volatile QoS) and never completes it.
        """
        for attempt in range(attempts):
            trial, first, _ = self.trial(WARMUP_SAMPLES, 60)
            try:
                return self.probe.log_line("identifier", (f"trial {trial} ",), 15, after=first)
            except TimeoutError:
                if attempt == attempts - 1:
                    raise
                print(
                    f"  (the identifier missed samples of warm-up trial {trial}; another)",
                    flush=True,
                )

    def realtime(self, samples):
        p = self.probe
        p.set_remote("plant_simulator", mode="realtime", **{"trial.samples": samples})
        p.subscribe_sensors(record_all=True)
        try:
            started = time.perf_counter()
            trial = p.new_trial()
            _, info = p.wait_for(
                lambda: (
                    p.announcements.get((trial, "complete"))
                    or p.announcements.get((trial, "aborted"))
                ),
                samples * 0.2 + 60,
                f"realtime trial {trial} to end",
            )
        finally:
            p.unsubscribe_sensors()
        if info.state != "complete":
            print(f"  (realtime trial {trial} aborted by the plant: {info.note})", flush=True)
        received = [(t, read_sensor(m, 3)) for t, m in p.sensors]
        received = [(t, s) for t, s in received if s.key.trial == trial]
        missed = 0
        for t, name, text in p.logs:
            if t >= started and name == "plant_simulator" and "deadline(s) missed" in text:
                missed = max(missed, int(text.split()[0]))
        return received, missed

    def cpu(self):
        """CPU seconds used so far by each node process."""
        return {name: cpu_seconds(p.pid) for name, p in self.processes.items()}

    def close(self):
        codes = {}
        for name, process in self.processes.items():
            codes[name] = process.stop()
        self.spinner.close()
        for log in self.logs.values():
            log.close()
        return codes


def _cpu_line(before, after, samples):
    return ", ".join(f"{name} {1e6 * (after[name] - before[name]) / samples:.0f}" for name in after)


def recorded_campaign(domain, workdir, trials, samples):
    """The graph campaign driver on the paper's setup, recording: (overall, steady samples/s, CPU us/sample)."""
    config = load_config(PAPER).replace(trial={"trials": trials, "samples": samples})
    ticks = []  # (monotonic, trials done, CPU seconds per node) after every trial

    def progress(*args):
        cpu = {name: cpu_seconds(p.pid) for name, p in driver.processes.items()}
        ticks.append(
            (time.monotonic(), args[6], {**cpu, "driver (this process)": time.process_time()})
        )

    driver = GraphCampaign(
        config, workdir / "campaign", progress=progress, domain_id=domain, campaign="bench"
    )
    start = time.monotonic()
    try:
        driver.run()
    finally:
        codes = driver.stop()
    (t0, n0, cpu0), (t1, n1, cpu1) = ticks[0], ticks[-1]
    total = n1 * samples
    return (
        total / (t1 - start),
        (n1 - n0) * samples / (t1 - t0),
        _cpu_line(cpu0, cpu1, (n1 - n0) * samples),
        total,
        codes,
    )


def _leftovers(marker):
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and marker.encode() in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:
            pass
    return found


def run_pingpong(domain, rounds, workdir, when):
    """Both executors (both sides alike); returns {executor: round trips/s}."""
    rates = {}
    for executor in EXECUTORS:
        elapsed = pingpong(domain, rounds, workdir, executor)
        rates[executor] = rounds / elapsed
        print(
            f"ping-pong {when}, 2 rclpy processes, {EXECUTORS[executor].__name__} both sides, "
            "3-joint JointState each way "
            f"(reliable, keep-all): {rounds} round trips in {elapsed:.2f} s = {rates[executor]:.0f} round trips/s "
            f"({1e6 / rates[executor]:.0f} us each)",
            flush=True,
        )
    return rates


def _foreign_rig_processes(marker):
    """Rig node processes on this machine that are not this run's (a shared machine's other tests)."""
    found = 0
    for entry in Path("/proc").iterdir():
        try:
            cmdline = (entry / "cmdline").read_bytes() if entry.name.isdigit() else b""
        except OSError:
            continue
        if b"lib/sma_nodes/" in cmdline and marker.encode() not in cmdline:
            found += 1
    return found


def _cpu_ticks():
    """(busy, steal, total) jiffies of the whole machine, from /proc/stat."""
    with open("/proc/stat") as f:
        values = [int(v) for v in f.readline().split()[1:]]
    idle = values[3] + values[4]
    steal = values[7] if len(values) > 7 else 0
    return sum(values[:8]) - idle - steal, steal, sum(values[:8])


def _machine(marker):
    return f"load average {os.getloadavg()[0]:.2f}, {_foreign_rig_processes(marker)} rig node process(es) of other runs"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--samples", type=int, default=10000, help="samples of the lockstep trial (default 10000)"
    )
    parser.add_argument(
        "--realtime-samples",
        type=int,
        default=150,
        help="samples of the 5 Hz realtime trial (default 150)",
    )
    parser.add_argument(
        "--pingpong-rounds",
        type=int,
        default=5000,
        help="timed ping-pong round trips (default 5000)",
    )
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument(
        "--campaign-trials",
        type=int,
        default=2,
        help="trials per population of the recorded campaign (default 2)",
    )
    parser.add_argument(
        "--campaign-samples",
        type=int,
        default=10000,
        help="samples per trial of the recorded campaign (default 10000)",
    )
    parser.add_argument("--skip-campaign", action="store_true")
    parser.add_argument(
        "--domain",
        type=int,
        default=None,
        help="ROS domain of the ping-pong (the graph uses the next); default 201..229 from the pid",
    )
    parser.add_argument("--pong", choices=sorted(EXECUTORS), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return pong_main(args.pong)

    wall = time.perf_counter()
    domain = args.domain if args.domain is not None else 201 + 3 * (os.getpid() % 10)
    workdir = Path(tempfile.mkdtemp(prefix="sma-graph-bench-"))
    ticks = _cpu_ticks()
    print(
        f"ROS domains {domain} (ping-pong) and {domain + 1} (graph), logs in {workdir}; {os.cpu_count()} cores, "
        f"{_machine(str(workdir))}",
        flush=True,
    )

    print(
        f"node executors (executor_class of the node classes as now on disk): {node_executors()}",
        flush=True,
    )
    pingpong_rates = run_pingpong(domain, args.pingpong_rounds, workdir, "before the graph")

    graph = Graph(domain + 1, workdir, WARMUP_SAMPLES)
    codes = None
    ratios = []
    try:
        timeout = 60 + args.samples / 100
        graph.start("plant_simulator")
        graph.start("sma_controller")
        graph.wait_graph(sensor_readers=1, excitation_readers=0)
        graph.trial(WARMUP_SAMPLES, 60)  # proves the loop is connected; not timed
        cpu = graph.cpu()
        _, first, complete = graph.trial(args.samples, timeout)
        rate = args.samples / (complete - first)
        ratios.append(("2 processes", rate))
        print(
            f"lockstep, plant_simulator + sma_controller (2 processes), position F = -0.5 K: {args.samples} samples in "
            f"{complete - first:.2f} s = {rate:.0f} samples/s ({1e6 / rate:.0f} us each); "
            f"CPU per sample (us): {_cpu_line(cpu, graph.cpu(), args.samples)}",
            flush=True,
        )

        graph.start("identifier")
        graph.wait_graph(sensor_readers=2, excitation_readers=1)
        graph.warm_up_identifier()
        cpu = graph.cpu()
        trial, first, complete = graph.trial(args.samples, timeout)
        rate = args.samples / (complete - first)
        ratios.append(("3 processes, with the identifier", rate))
        print(
            f"lockstep, plant_simulator + sma_controller + identifier (3 processes): {args.samples} samples in "
            f"{complete - first:.2f} s = {rate:.0f} samples/s ({1e6 / rate:.0f} us each); "
            f"CPU per sample (us): {_cpu_line(cpu, graph.cpu(), args.samples)}",
            flush=True,
        )
        identified, text = graph.probe.log_line(
            "identifier", (f"trial {trial} ", " identified: "), 120, after=first
        )
        print(
            f"identifier: trial of {args.samples} samples identified {identified - complete:.2f} s after 'complete' "
            f"({text.split(': ', 1)[-1]})",
            flush=True,
        )

        if not args.skip_realtime:
            received, missed = graph.realtime(args.realtime_samples)
            if len(received) < 3:
                print(
                    f"realtime 5 Hz: only {len(received)} of {args.realtime_samples} samples "
                    "arrived; no period figures",
                    flush=True,
                )
            else:
                arrivals = np.array([t for t, _ in received])
                deviation = np.abs(np.diff(arrivals) - 0.2) * 1e3
                worst = int(np.argmax(deviation))
                print(
                    f"realtime 5 Hz, 3 processes, {len(received)} of {args.realtime_samples} "
                    "samples: |period - 200 ms| at the probe "
                    f"median {np.median(deviation):.2f} ms, p99 {np.percentile(deviation, 99):.2f} "
                    "ms (targets < 2 and < 10 ms), "
                    f"max {deviation.max():.2f} ms (samples {worst}-{worst + 1}); "
                    f"{int(np.sum(deviation > 10))} period(s) off by > 10 ms; "
                    f"missed command deadlines {missed}",
                    flush=True,
                )
                spacing = np.diff([s.stamp_ns for _, s in received])
                indices = [s.key.index for _, s in received]
                exact = int(np.sum(spacing == 200_000_000))
                order = (
                    f"0..{indices[-1]} in order"
                    if indices == list(range(len(indices)))
                    else "NOT in order"
                )
                print(
                    f"realtime sim-time stamps: {exact} of {spacing.size} spacings exactly 200 ms "
                    f"(min {spacing.min() / 1e6:.3f}, "
                    f"max {spacing.max() / 1e6:.3f} ms); sample indices {order}",
                    flush=True,
                )
    finally:
        codes = graph.close()
    if not args.skip_campaign:
        overall, steady, cpu, total, campaign_codes = recorded_campaign(
            domain + 2, workdir, args.campaign_trials, args.campaign_samples
        )
        print(
            f"recorded graph campaign (paper setup, 7 populations x {args.campaign_trials} trials "
            f"x {args.campaign_samples} samples, "
            f"bags recorded): {overall:.0f} samples/s over the run ({total} samples, start-up "
            f"included), {steady:.0f} samples/s "
            "from the first trial's end to the last's (target >= 2500); CPU per sample (us): "
            f"{cpu}; node exit codes {campaign_codes}",
            flush=True,
        )
    # once more after the graph: the machine is shared, so the limit is the best of the runs
    for executor, rate in run_pingpong(
        domain, args.pingpong_rounds, workdir, "after the graph"
    ).items():
        pingpong_rates[executor] = max(rate, pingpong_rates[executor])
    best = max(pingpong_rates, key=pingpong_rates.get)
    limit = pingpong_rates[best]
    for name, rate in ratios:
        print(
            f"ratio lockstep / ping-pong limit ({name}): {rate:.0f} / {limit:.0f} = "
            f"{100 * rate / limit:.1f} % (target >= 55 % with the identifier; "
            f"limit: best ping-pong, {EXECUTORS[best].__name__}; against the best {SingleThreadedExecutor.__name__} "
            f"ping-pong {100 * rate / pingpong_rates['single']:.1f} %)"
        )
    leftovers = _leftovers(str(workdir))
    print(f"node exit codes {codes}; leftover processes: {leftovers or 'none'}")
    busy, steal, total = (b - a for a, b in zip(ticks, _cpu_ticks()))
    print(
        f"machine during the run: {100 * busy / total:.0f} % of {os.cpu_count()} cores busy (all processes), "
        f"steal {100 * steal / total:.1f} %; now {_machine(str(workdir))}"
    )
    print(f"wall time {time.perf_counter() - wall:.1f} s")
    return 0


if __name__ == "__main__":
    with recorded():
        code = main()
    sys.exit(code)
