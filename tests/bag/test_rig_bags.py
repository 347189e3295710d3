"""Bags recorded by the rig's identifier: read by independent readers, replayed, re-identified."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from queue import SimpleQueue

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sma_msgs_py import topics
from sma_nodes.bag import open_bag, repair_bag
from sma_nodes.campaign.launcher import start_node, write_params_file
from sma_nodes.identifier.offline import identify_bags
from sma_nodes.identifier.recorder import bag_name
from sma_nodes.nodes.bag_replay import BagReplay
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from ..graph.harness import SAMPLE_STREAMS, InProcessGraph, Probe, fresh_domain, wait_until
from . import read_with_mcap_ros2

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES = 1500
INPUTS = [
    topics.TRIAL,
    topics.TRUTH,
    topics.ACTIVE_GAIN,
    topics.SENSORS,
    topics.EXCITATION,
    topics.CLOCK,
]
PUBLISHED = SAMPLE_STREAMS + [
    (Clock, topics.CLOCK, topics.CLOCK_QOS),
    (DiagnosticArray, topics.TRIAL, topics.EVENT_QOS),
    (Float64MultiArray, topics.TRUTH, topics.EVENT_QOS),
    (Float64MultiArray, topics.IDENTIFIED, topics.REPORT_QOS),
]


def _trial_ids(received):
    """Trial ids in the order the probe first saw them."""
    return list(dict.fromkeys(m.header.frame_id.split("/")[1] for _, m in received[topics.SENSORS]))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two healthy and two damaged trials recorded live, with what a probe saw published."""
    directory = tmp_path_factory.mktemp("bags")
    graph = InProcessGraph()
    plant = graph.add(PlantSimulator, {"trial.samples": SAMPLES, "trial.seed": 3})
    graph.add(SmaController, {"trial.samples": SAMPLES, "trial.seed": 3})
    identifier = graph.add(Identifier, {"record_dir": str(directory), "campaign": "test"})
    probe = graph.add(Probe, subscriptions=PUBLISHED)
    graph.start()
    try:
        for label, population, damage in (
            ("open_loop/healthy", "healthy", 0.0),
            ("open_loop/damaged", "damaged", 0.01),
        ):
            assert probe.set_remote(
                "plant_simulator",
                label=label,
                population=population,
                trial_index=0,
                **{"damage.fraction": damage},
            ).successful
            for _ in range(2):
                assert probe.call(topics.NEW_TRIAL).success
                wait_until(lambda: plant.info.state != "running", 60, "the trial")
            wait_until(
                lambda label=label: len(identifier.populations.get(label, [])) == 2,
                60,
                f"{label} identified",
            )
        wait_until(lambda: all(f.done() for f in identifier.pending), 30, "the identifications")
        live = {label: identifier.summary(label) for label in identifier.populations}
        late = identifier.recorder.late
    finally:
        graph.close()
    return directory, probe.received, live, late


def test_rosbags_reads_what_was_published(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    directory, received, _, late = recorded
    assert late == 0
    bag = directory / bag_name("test", "open_loop/healthy")
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        positions = [
            reader.deserialize(raw, conn.msgtype).position.tolist()
            for conn, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == topics.SENSORS]
            )
        ]
    assert (
        types[topics.SENSORS] == "sensor_msgs/msg/JointState"
        and types[topics.CLOCK] == "rosgraph_msgs/msg/Clock"
    )
    for topic in (topics.SENSORS, topics.EXCITATION, topics.ACTUATOR):
        assert counts[topic] == 2 * SAMPLES, topic
    assert (
        counts[topics.CLOCK] == 2 * SAMPLES // 50
    )  # sim time advances every 50th sample (clock_every)
    assert counts[topics.IDENTIFIED] == 2
    healthy_trials = _trial_ids(received)[:2]
    published = [
        list(m.position)
        for _, m in received[topics.SENSORS]
        if m.header.frame_id.split("/")[1] in healthy_trials
    ]
    assert positions == published


def test_mcap_ros2_support_reads_every_trial_file(recorded):
    directory, received, _, _ = recorded
    bag = open_bag(directory / bag_name("test", "open_loop/damaged"))
    efforts = []
    for summary in bag.files:
        efforts += [
            list(ros.effort)
            for _, _, ros in read_with_mcap_ros2(summary.path, topics=[topics.EXCITATION])
        ]
    damaged_trials = _trial_ids(received)[2:]
    published = [
        list(m.effort)
        for _, m in received[topics.EXCITATION]
        if m.header.frame_id.split("/")[1] in damaged_trials
    ]
    assert efforts == published and len(efforts) == 2 * SAMPLES
    assert [t.status for t in bag.trials] == ["ok", "ok"]


def test_offline_re_identification_equals_live(recorded):
    directory, _, live, _ = recorded
    document = identify_bags([directory])
    for label in ("open_loop/healthy", "open_loop/damaged"):
        case, population = label.split("/")
        np.testing.assert_allclose(
            document["cases"][case][population]["K_diag"], live[label]["K_diag"], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            document["cases"][case][population]["K_diag_true"],
            live[label]["K_diag_true"],
            rtol=0,
            atol=1e-12,
        )
    assert len(document["cases"]["open_loop"]["T"]) == 3


def test_replay_through_the_graph_re_identifies_exactly(recorded):
    directory, _, live, _ = recorded
    graph = InProcessGraph()
    # at rate 0 on a loaded machine a trial's last samples can reach the identifier seconds
    # after its completion announcement (another topic): late, not lost
    identifier = graph.add(Identifier, {"gap_grace_s": 60.0})
    replay = graph.add(
        BagReplay,
        {
            "bag": str(directory / bag_name("test", "open_loop/healthy")),
            "rate": 0.0,
            "wait_for_subscribers": 1,
            "topics": INPUTS,
        },
    )
    graph.start()
    try:
        wait_until(
            lambda: len(identifier.populations.get("open_loop/healthy", [])) == 2,
            300,  # two CPU hogs made this take longer than 60 s
            "the replayed trials identified",
        )
        replayed = identifier.summary("open_loop/healthy")
    finally:
        graph.close()
    assert replay.published == sum(
        open_bag(replay.bag.directory).topics[t].message_count for t in INPUTS
    )
    np.testing.assert_allclose(
        replayed["K_diag"], live["open_loop/healthy"]["K_diag"], rtol=0, atol=1e-12
    )
    for a, b in zip(replayed["trials"], live["open_loop/healthy"]["trials"]):
        np.testing.assert_allclose(a["M"], b["M"], rtol=0, atol=1e-12)


class _LaggingCommandsIdentifier(Identifier):
    """The identifier whose commands reach its recorder a second late, as from a controller whose
    writer lags behind the plant's under load; its other topics come as they come."""

    LAG_S = 1.0

    def _recording(self, msg_type, topic, callback):
        receive = super()._recording(msg_type, topic, callback)
        if topic != topics.ACTUATOR:
            return receive
        queue = SimpleQueue()

        def deliver():  # commands are recorded only, under the recorder's lock: any thread may
            while True:
                due, data = queue.get()
                time.sleep(max(0.0, due - time.monotonic()))
                receive(data)

        threading.Thread(target=deliver, daemon=True).start()
        return lambda data: queue.put((time.monotonic() + self.LAG_S, data))


def test_trials_that_follow_each_other_at_once_keep_every_sample_of_a_lagging_stream(tmp_path):
    """The next trial begins while the identifier's commands still lag behind: every bag is whole."""
    graph = InProcessGraph()
    plant = graph.add(PlantSimulator, {"trial.samples": SAMPLES, "trial.seed": 5})
    graph.add(SmaController, {"trial.samples": SAMPLES, "trial.seed": 5})
    identifier = graph.add(
        _LaggingCommandsIdentifier,
        {"record_dir": str(tmp_path), "campaign": "lag", "gap_grace_s": 60.0},
    )
    probe = graph.add(Probe)
    graph.start()
    try:
        # two trials: a third one announced while both wait would end the first (one may wait)
        for _ in range(2):
            assert probe.call(topics.NEW_TRIAL).success
            wait_until(lambda: plant.info.state != "running", 120, "the trial")
        wait_until(
            lambda: len(open_bag(tmp_path / bag_name("lag", "open_loop/healthy")).trials) == 2,
            300,
            "both trials' files closed",
        )
        late = identifier.recorder.late
    finally:
        graph.close()
    bag = open_bag(tmp_path / bag_name("lag", "open_loop/healthy"))
    assert [t.status for t in bag.trials] == ["ok"] * 2, f"{late} late messages"
    # every sample of every stream in its trial's file: nothing lost (a message the recorder counts
    # late beside whole files is a surplus one: CI once saw that, with every file whole)
    for summary in bag.files:
        counted = {}
        for channel, _, _ in read_with_mcap_ros2(summary.path, topics=list(topics.SAMPLE_TOPICS)):
            counted[channel.topic] = counted.get(channel.topic, 0) + 1
        assert counted == dict.fromkeys(topics.SAMPLE_TOPICS, SAMPLES), (summary.path, late)


@pytest.mark.parametrize("command", ["replay", "identify"])
def test_a_bag_that_is_not_the_rigs_is_refused_in_one_line(tmp_path, command):
    (tmp_path / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 9\n")
    if command == "replay":
        args = [
            sys.executable,
            "-m",
            "sma_nodes.nodes.bag_replay",
            "--ros-args",
            "-p",
            f"bag:={tmp_path}",
        ]
    else:
        args = [
            sys.executable,
            "-m",
            "sma_nodes.cli",
            "identify",
            str(tmp_path),
            "--out",
            str(tmp_path / "out"),
        ]
    run = subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(fresh_domain())},
    )
    assert run.returncode == 2, run.stderr
    assert str(tmp_path) in run.stderr and "Traceback" not in run.stderr


def test_sigkill_of_the_recording_identifier_keeps_completed_trials(tmp_path):
    """Kill the identifier process mid-trial: every completed trial stays readable."""
    from mcap.reader import make_reader

    record = tmp_path / "bags"
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    params = (
        Path(__file__).resolve().parents[2]
        / "sma_nodes"
        / "sma_nodes"
        / "config"
        / "paper_params.yaml"
    )
    overrides = write_params_file(
        tmp_path / "o.yaml",
        {"trial": {"samples": SAMPLES}},
        {"identifier": {"record_dir": str(record), "campaign": "crash"}},
    )
    logs = {
        name: open(tmp_path / f"{name}.log", "w")
        for name in ("plant_simulator", "sma_controller", "identifier")
    }
    processes = {}
    graph = InProcessGraph(domain)
    try:  # a failure while starting stops what has started
        for name, log in logs.items():
            processes[name] = start_node(name, (params, overrides), env=env, log=log)
        probe = graph.add(
            Probe,
            subscriptions=[
                (Float64MultiArray, topics.IDENTIFIED, topics.REPORT_QOS),
                (JointState, topics.SENSORS, topics.STREAM_QOS),
            ],
        )
        graph.start()
        # the recording identifier reads the commands too
        probe.wait_connected(
            {
                "plant_simulator": {"sensors": 3, "trial": 1},
                "sma_controller": {"excitation": 1, "commands": 2},
                "identifier": {},
            },
            30,
        )
        wait_until(
            lambda: probe.count_publishers(topics.IDENTIFIED) >= 1,
            30,
            "the identifier's result writer",
        )
        for done in (1, 2):
            assert probe.call(topics.NEW_TRIAL).success
            wait_until(
                lambda done=done: len(probe.received[topics.IDENTIFIED]) == done,
                60,
                f"trial {done} identified",
            )
        # a long third trial: the loop must still be inside it when the kill lands
        assert probe.set_remote("plant_simulator", **{"trial.samples": 100 * SAMPLES}).successful
        assert probe.call(topics.NEW_TRIAL).success
        wait_until(
            lambda: len(probe.received[topics.SENSORS]) > 2 * SAMPLES + 300, 60, "trial 3 under way"
        )
        processes["identifier"].popen.send_signal(signal.SIGKILL)
        processes["identifier"].popen.wait()
    finally:
        for process in processes.values():
            process.stop()
        graph.close()
        for log in logs.values():
            log.close()
    bag = record / bag_name("crash", "open_loop/healthy")
    listed = open_bag(bag)
    assert [t.status for t in listed.trials] == ["ok", "ok"]
    for summary in listed.files:
        with open(summary.path, "rb") as stream:
            reader = make_reader(stream)
            assert sum(1 for _ in reader.iter_messages(topics=[topics.SENSORS])) == SAMPLES
    report = repair_bag(bag)
    repaired = open_bag(bag)
    assert [t.status for t in repaired.trials][:2] == ["ok", "ok"], str(report)
    if len(repaired.trials) == 3:
        assert repaired.trials[2].status == "aborted"
