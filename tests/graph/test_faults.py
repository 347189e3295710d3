"""Fault injection: malformed input, strangers, a lossy link, an unstable loop, dead nodes.

Every test name contains ``fault`` (``pytest -k fault``); each adds what it
tried to the session tally printed at the end.
"""

import json
import math
import os
import signal
import threading

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from sma_msgs_py import topics
from sma_msgs_py.convert import SampleKey, force_message, read_force, read_sensor, sensor_message
from sma_nodes.bag import open_bag
from sma_nodes.campaign.driver import GraphCampaign
from sma_nodes.core.campaign import run_campaign, run_population_trial
from sma_nodes.core.config import CampaignConfig
from sma_nodes.core.trial import noise_levels
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from ..agreement import assert_results_agree
from .harness import (
    InProcessGraph,
    Probe,
    fresh_domain,
    heartbeat,
    plant_mid_trial,
    wait_until,
)

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES = 1500
CONFIG = CampaignConfig().replace(trial={"samples": SAMPLES, "seed": 21})


def _rig(identifier_args=None, **plant):
    graph = InProcessGraph()
    common = {"trial.samples": SAMPLES, "trial.seed": 21}
    graph.plant = graph.add(PlantSimulator, {**common, **plant})
    graph.controller = graph.add(SmaController, common)
    graph.identifier = (
        graph.add(Identifier, cli_args=identifier_args)
        if identifier_args
        else graph.add(Identifier)
    )
    graph.probe = graph.add(Probe, subscriptions=[(JointState, topics.SENSORS, topics.STREAM_QOS)])
    return graph


def _recorded_samples_lost(bag_dir, ok_trials):
    """Open a bag with rosbags and check it holds ``ok_trials`` completed trials; samples missing from them."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        decoded = sum(
            1
            for connection, _, raw in reader.messages()
            if connection.topic == topics.SENSORS and reader.deserialize(raw, connection.msgtype)
        )
    bag = open_bag(bag_dir)
    ok = [t for t in bag.trials if t.status == "ok"]
    assert len(ok) == ok_trials, (bag_dir.name, [(t.trial_id, t.status) for t in bag.trials])
    assert decoded >= ok_trials * SAMPLES
    return sum(
        SAMPLES - sum(1 for _ in bag.messages(topics=[topics.SENSORS], trials=[t.trial_id]))
        for t in ok
    )


def _first_healthy_trial_offline():
    """What the offline core identifies for the rig's first open-loop healthy trial (steppers,
    the path the nodes run)."""
    return run_population_trial(
        CONFIG,
        "open_loop",
        None,
        "healthy",
        0,
        noise_levels(CONFIG, "open_loop", None),
        simulation="stepper",
    )


def test_fault_malformed_and_foreign_samples_are_rejected_counted_and_reported(fault_tally):
    graph = _rig()
    stranger = graph.add(Probe)
    sensors = stranger.create_publisher(JointState, topics.SENSORS, topics.STREAM_QOS)
    commands = stranger.create_publisher(JointState, topics.ACTUATOR, topics.STREAM_QOS)
    graph.start()
    try:
        wait_until(
            lambda: (
                sensors.get_subscription_count() >= 3 and commands.get_subscription_count() >= 1
            ),
            10,
            "the stranger to connect",
        )
        bad = []
        nan = sensor_message(SampleKey("rig", 1, 1), 0, np.zeros(6))
        nan.position[0] = math.nan
        short = sensor_message(SampleKey("rig", 1, 2), 0, np.zeros(6))
        short.velocity = [0.0]
        names = sensor_message(SampleKey("rig", 1, 3), 0, np.zeros(6))
        names.name = ["a", "b", "c"]
        key = sensor_message(SampleKey("rig", 1, 4), 0, np.zeros(6))
        key.header.frame_id = "no key"
        foreign = sensor_message(SampleKey("intruder", 1, 5), 0, np.zeros(6))
        bad += [nan, short, names, key, foreign]
        for msg in bad:
            sensors.publish(msg)
        # a stranger's commands must not drive the structure
        intruder_commands = [
            force_message(SampleKey("intruder", 0, 0), 0, [100.0, 0.0, 0.0]),
            force_message(SampleKey("rig", 123, 0), 0, [100.0, 0.0, 0.0]),
        ]
        for msg in intruder_commands:
            commands.publish(msg)
        wait_until(
            lambda: graph.controller.rejected.total >= 5 and graph.plant.rejected.total >= 2,
            10,
            "the rejections",
        )
        assert set(graph.controller.rejected.counts) == {
            "non_finite",
            "length",
            "names",
            "key",
            "foreign",
        }
        assert graph.plant.rejected.counts == {"no_trial": 2}
        wait_until(
            lambda: heartbeat(graph.probe, "sma_controller").get("rejected_foreign") == 1,
            10,
            "the controller's /diagnostics",
        )
        # the rig still identifies exactly what the offline core does
        assert graph.probe.call(topics.NEW_TRIAL).success
        sensors.publish(foreign)
        commands.publish(
            force_message(SampleKey("intruder", graph.plant.trial_id, 0), 0, [100.0, 0.0, 0.0])
        )
        # malformed commands while the trial runs
        running = SampleKey("rig", graph.plant.trial_id, 1)
        nan_force = force_message(running, 0, [math.nan, 0.0, 0.0])
        short_force = force_message(running, 0, [1.0, 0.0, 0.0])
        short_force.effort = [1.0]
        named_force = force_message(running, 0, [1.0, 0.0, 0.0])
        named_force.name = ["a", "b", "c"]
        bad_commands = [nan_force, short_force, named_force]
        for msg in bad_commands:
            commands.publish(msg)
        wait_until(
            lambda: len(graph.identifier.populations.get("open_loop/healthy", [])) == 1,
            60,
            "the trial identified",
        )
        assert {
            k: graph.plant.rejected.counts.get(k) for k in ("non_finite", "length", "names")
        } == {"non_finite": 1, "length": 1, "names": 1}
        offline = _first_healthy_trial_offline()
        np.testing.assert_allclose(
            graph.identifier.populations["open_loop/healthy"][0][1].K, offline.K, rtol=0, atol=1e-12
        )
        assert graph.plant.rejected.counts.get("foreign") == 1
    finally:
        graph.close()
    fault_tally["bad inputs rejected"] += len(bad) + len(intruder_commands) + 2 + len(bad_commands)


def test_fault_a_lossy_best_effort_link_gives_gaps_that_are_never_identified(fault_tally, tmp_path):
    """The identifier reads the samples best-effort through a relay that drops some.

    Of three trials, the relay drops every 100th sensor sample of the first and
    every 150th excitation sample of the third; only the second is identified.
    """
    lossy = {topics.SENSORS: "/rig/sensors_lossy", topics.EXCITATION: "/rig/excitation_lossy"}
    remaps = [arg for topic, relayed in lossy.items() for arg in ("-r", f"{topic}:={relayed}")]
    record = tmp_path / "bags"
    graph = _rig(
        identifier_args=[
            "--ros-args",
            *remaps,
            "-p",
            "sample_reliability:=best_effort",
            "-p",
            f"results_dir:={tmp_path}",
            "-p",
            # a late sample is not a lost one: on a loaded machine one may come seconds late
            "gap_grace_s:=5.0",
            "-p",
            f"record_dir:={record}",
        ]
    )
    relay = graph.add(Probe)
    trials, dropped = [], {1: {}, 2: {}, 3: {}}
    drop_every = {(1, "measured"): 100, (3, "excitation"): 150}

    def relayed(topic, stream):
        out = relay.create_publisher(JointState, lossy[topic], topics.BEST_EFFORT_STREAM_QOS)

        def forward(msg):
            key = read_sensor(msg, 3).key if stream == "measured" else read_force(msg, 3).key
            if key.trial not in trials:
                trials.append(key.trial)
            ordinal = trials.index(key.trial) + 1
            every = drop_every.get((ordinal, stream))
            if every and key.index % every == every // 2:
                dropped[ordinal][stream] = dropped[ordinal].get(stream, 0) + 1
            else:
                out.publish(msg)

        relay.create_subscription(JointState, topic, forward, topics.STREAM_QOS)
        return out

    outputs = [relayed(topics.SENSORS, "measured"), relayed(topics.EXCITATION, "excitation")]
    graph.start()
    try:
        wait_until(
            lambda: all(out.get_subscription_count() >= 1 for out in outputs),
            10,
            "the identifier behind the relay",
        )
        for _ in range(3):
            assert graph.probe.call(topics.NEW_TRIAL).success
            wait_until(lambda: graph.plant.info.state == "complete", 60, "the trial to complete")
        wait_until(
            lambda: (
                len(graph.identifier.book.discarded) == 2
                and graph.identifier.populations.get("open_loop/healthy")
            ),
            60,
            "two gaps and one identified trial",
        )
        assert dropped == {1: {"measured": 15}, 2: {}, 3: {"excitation": 10}}
        reasons = {info.trial: reason for info, reason in graph.identifier.book.discarded}
        assert reasons == {
            trials[0]: "gap: samples missing {'measured': 15}",
            trials[2]: "gap: samples missing {'excitation': 10}",
        }
        assert [info.trial for info, _ in graph.identifier.populations["open_loop/healthy"]] == [
            trials[1]
        ]
        wait_until(
            lambda: len(list(tmp_path.glob("open_loop_healthy/invalid_*.json"))) == 2,
            10,
            "the invalid markers",
        )
        for marker in tmp_path.glob("open_loop_healthy/invalid_*.json"):
            assert json.loads(marker.read_text())["reason"] in reasons.values()
        wait_until(
            lambda: heartbeat(graph.probe, "identifier").get("discarded_trials") == 2,
            10,
            "the identifier's /diagnostics",
        )
        assert heartbeat(graph.probe, "identifier")["rejected_gap"] == 2
    finally:
        graph.close()
    # the bag holds the identified trial whole and marks the two with gaps invalid
    assert [t.status for t in open_bag(record / "campaign__open_loop_healthy").trials] == [
        "invalid",
        "ok",
        "invalid",
    ]
    lost = _recorded_samples_lost(record / "campaign__open_loop_healthy", 1)
    fault_tally["bad inputs rejected"] += 25
    fault_tally["faults survived"] += 2
    fault_tally["recorded samples lost"] += lost
    assert lost == 0


def test_fault_duplicated_and_out_of_order_samples_are_refused_and_the_trial_still_identified_exactly(
    fault_tally,
):
    """A relay between the plant and the controller and identifier repeats every
    100th sensor sample and, before every 100th + 50, sends a forged next sample
    stamped in the past; a stranger repeats every 100th + 20 command."""
    meddled = "/rig/sensors_meddled"
    remap = ["--ros-args", "-r", f"{topics.SENSORS}:={meddled}"]
    graph = InProcessGraph()
    common = {"trial.samples": SAMPLES, "trial.seed": 21}
    graph.plant = graph.add(PlantSimulator, common)
    graph.controller = graph.add(SmaController, common, cli_args=remap)
    graph.identifier = graph.add(Identifier, cli_args=remap)
    graph.probe = graph.add(Probe)
    relay = graph.add(Probe)
    out = relay.create_publisher(JointState, meddled, topics.STREAM_QOS)
    repeat = relay.create_publisher(JointState, topics.ACTUATOR, topics.STREAM_QOS)
    injected = {"duplicate": 0, "out_of_order": 0, "stale": 0}

    def forward(msg):
        sample = read_sensor(msg, 3)
        k = sample.key.index
        if k % 100 == 50:
            forged = sensor_message(
                SampleKey(sample.key.rig, sample.key.trial, k + 1),
                sample.stamp_ns - 200_000_000,
                np.full(6, 1e3),
            )
            out.publish(forged)
            injected["out_of_order"] += 1
        out.publish(msg)
        if k % 100 == 10:
            out.publish(msg)
            injected["duplicate"] += 1

    repeated = set()

    def repeat_command(msg):
        key = read_force(msg, 3).key
        if key.index % 100 == 20 and key not in repeated:  # the relay hears its own repeats too
            repeated.add(key)
            repeat.publish(msg)
            injected["stale"] += 1

    relay.create_subscription(JointState, topics.SENSORS, forward, topics.STREAM_QOS)
    relay.create_subscription(JointState, topics.ACTUATOR, repeat_command, topics.STREAM_QOS)
    graph.start()
    try:
        wait_until(
            lambda: out.get_subscription_count() >= 2 and repeat.get_subscription_count() >= 1,
            10,
            "the relay to connect",
        )
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(
            lambda: len(graph.identifier.populations.get("open_loop/healthy", [])) == 1,
            60,
            "the trial identified",
        )
        assert injected == {"duplicate": 15, "out_of_order": 15, "stale": 15}
        assert graph.controller.rejected.counts == {"duplicate": 15, "out_of_order": 15}
        assert graph.identifier.rejected.counts == {"duplicate": 15, "out_of_order": 15}
        assert graph.plant.rejected.counts == {"stale": 15}
        # not one forged or repeated sample reached the identification
        offline = _first_healthy_trial_offline()
        np.testing.assert_allclose(
            graph.identifier.populations["open_loop/healthy"][0][1].K, offline.K, rtol=0, atol=1e-12
        )
        wait_until(
            lambda: heartbeat(graph.probe, "sma_controller").get("rejected_out_of_order") == 15,
            10,
            "the controller's /diagnostics",
        )
    finally:
        graph.close()
    fault_tally["bad inputs rejected"] += sum(injected.values())


def test_fault_a_destabilising_gain_trips_the_interlock_within_one_sample(fault_tally, tmp_path):
    graph = _rig(
        identifier_args=["--ros-args", "-p", f"record_dir:={tmp_path}"], max_displacement=5.0
    )
    graph.start()
    try:
        # a hand-set gain that makes the sampled loop unstable (refused at design time, see test_design)
        assert graph.probe.set_remote(
            "sma_controller", mode="position", gain=(8.0 * np.eye(3)).ravel().tolist()
        ).successful
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(lambda: graph.plant.info.state != "running", 60, "the trial to stop")
        assert graph.plant.info.state == "aborted" and graph.plant.info.note.startswith("interlock")
        assert graph.plant.trips == 1 and graph.plant.plant.sample < SAMPLES
        published = np.array(
            [read_sensor(m, 3).values for _, m in graph.probe.received[topics.SENSORS]]
        )
        assert np.all(np.isfinite(published))
        # the sample that crossed the limit was never published: the last one is within it, plus noise
        assert np.abs(published[:, :3]).max() <= 5.0 + 0.1
        wait_until(
            lambda: len(graph.identifier.book.discarded) == 1,
            10,
            "the identifier to discard the trial",
        )
        wait_until(
            lambda: heartbeat(graph.probe, "plant_simulator").get("interlock_trips") == 1,
            10,
            "the plant's /diagnostics",
        )
        # and the rig recovers: a sane gain runs a full trial
        assert graph.probe.set_remote("sma_controller", mode="open_loop").successful
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(
            lambda: len(graph.identifier.populations.get("open_loop/healthy", [])) == 1,
            60,
            "a trial after the trip",
        )
    finally:
        graph.close()
    # the bag: the tripped trial aborted, the next one whole
    bag = tmp_path / "campaign__open_loop_healthy"
    assert [t.status for t in open_bag(bag).trials] == ["aborted", "ok"]
    lost = _recorded_samples_lost(bag, 1)
    fault_tally["faults survived"] += 1
    fault_tally["recorded samples lost"] += lost
    assert lost == 0


def test_fault_killed_nodes_are_restarted_and_the_campaign_equals_an_uninterrupted_one(
    fault_tally, tmp_path
):
    """SIGKILL the controller, the identifier, then the plant, mid-trial: the driver restarts them and retries.

    The restarted plant announces a new trial id; the identifier discards the cut trial as superseded.
    """
    config = CampaignConfig().replace(
        trial={"samples": SAMPLES, "trials": 3, "seed": 4}, control={"cases": ["open_loop"]}
    )
    driver = GraphCampaign(
        config,
        tmp_path / "run",
        domain_id=fresh_domain(),
        trial_timeout=120,
        node_overrides={"plant_simulator": {"command_timeout_s": 1.0}},
    )
    kills, killers = [], []

    def kill_during_next_trial(target):
        plant = driver.processes["plant_simulator"]
        wait_until(lambda: plant_mid_trial(plant), 60, "the next trial under way")
        os.kill(driver.processes[target].pid, signal.SIGKILL)

    def progress(case, population, trial, trials, rate, eta, done, total):
        # after the first design trial kill the controller, after the first healthy one the identifier,
        # after the first damaged one the plant
        target = {
            ("design", 1): "sma_controller",
            ("healthy", 1): "identifier",
            ("damaged", 1): "plant_simulator",
        }.get((population, trial))
        if target is not None and target not in kills:
            kills.append(target)
            killers.append(threading.Thread(target=kill_during_next_trial, args=(target,)))
            killers[-1].start()

    driver.progress = progress
    try:
        document = driver.run()
    finally:
        for thread in killers:
            thread.join()
        codes = driver.stop()
    assert kills == ["sma_controller", "identifier", "plant_simulator"]
    reasons = [reason for _, _, reason in driver.retried]
    died = {f"rig/{name} died" for name in ("sma_controller", "identifier", "plant_simulator")}
    assert died <= set(reasons), driver.retried
    cut = [
        json.loads(p.read_text())["reason"]
        for p in (tmp_path / "run" / "trials" / "open_loop_damaged").glob("invalid_*.json")
    ]
    assert len(cut) == 1 and cut[0].startswith("superseded by trial"), cut
    assert all(code == 0 for code in codes.values()), codes
    assert_results_agree(document, run_campaign(config, simulation="stepper"))
    lost = sum(
        _recorded_samples_lost(tmp_path / "run" / "bags" / f"paper__{label}", 3)
        for label in ("design", "open_loop_healthy", "open_loop_damaged")
    )
    fault_tally["faults survived"] += len(kills)
    fault_tally["recorded samples lost"] += lost
    assert lost == 0


def test_fault_realtime_plant_stops_when_the_controller_is_lost(fault_tally, tmp_path):
    graph = _rig(
        identifier_args=["--ros-args", "-p", f"record_dir:={tmp_path}"],
        mode="realtime",
        command_timeout_s=0.6,
    )
    graph.start()
    try:
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(lambda: graph.plant.plant.sample >= 5, 30, "a few realtime samples")
        graph.executor.remove_node(graph.controller)  # the controller falls silent
        wait_until(lambda: graph.plant.info.state == "aborted", 30, "the plant to give up")
        assert (
            "deadlines missed in a row" in graph.plant.info.note
            and graph.plant.missed_deadlines >= 3
        )
        assert np.all(graph.plant.plant.state == 0.0)  # at rest, no force
        wait_until(
            lambda: len(graph.identifier.book.discarded) == 1,
            10,
            "the identifier to discard the trial",
        )
    finally:
        graph.executor.add_node(graph.controller)
        graph.close()
    assert [t.status for t in open_bag(tmp_path / "campaign__open_loop_healthy").trials] == [
        "aborted"
    ]
    _recorded_samples_lost(tmp_path / "campaign__open_loop_healthy", 0)
    fault_tally["faults survived"] += 1


def test_fault_bad_parameters_are_refused_with_a_reason_and_the_old_value_kept(fault_tally):
    graph = _rig()
    graph.start()
    cases = [
        ("plant_simulator", {"structure.mass": -1.0}, "structure.mass: must be > 0"),
        ("plant_simulator", {"structure.mass": 0.0}, "structure.mass: must be > 0"),
        (
            "plant_simulator",
            {"structure.stiffness": [10.0, -1.0, 10.0]},
            "structure.stiffness: must be > 0",
        ),
        ("plant_simulator", {"damage.fraction": 1.0}, "damage.fraction: must be < 1"),
        ("plant_simulator", {"damage.fraction": -0.1}, "damage.fraction out of range"),
        ("plant_simulator", {"mode": "fast"}, "mode must be one of"),
        ("plant_simulator", {"max_force": 0.0}, "max_force must be positive"),
        ("sma_controller", {"mode": "velocity"}, "mode must be one of"),
        ("sma_controller", {"mode": "full_state", "gain": [1.0] * 9}, "needs 18 finite values"),
        (
            "sma_controller",
            {"mode": "position", "gain_source": "topic"},
            "no designed position gain",
        ),
        ("identifier", {"identification.observer_order": 0}, "out of range"),
    ]
    try:
        for node, values, reason in cases:
            result = graph.probe.set_remote(node, **values)
            assert not result.successful and reason in result.reason, (node, values, result.reason)
        assert graph.plant.get_parameter("structure.mass").value == 1.0
        assert graph.controller.get_parameter("mode").value == "open_loop"
    finally:
        graph.close()
    fault_tally["bad inputs rejected"] += len(cases)


def test_fault_bad_files_get_one_line_naming_the_file_the_key_and_the_problem(
    fault_tally, tmp_path
):
    import subprocess
    import sys

    from sma_nodes.bag import BagWriter, TopicInfo

    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("trial: {samples: 2000, trails: 3}\n")
    typed = tmp_path / "typed.yaml"
    typed.write_text("sensors: {rate_hz: fast}\n")
    foreign = tmp_path / "foreign_bag"
    foreign.mkdir()
    (foreign / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
    )
    truncated = tmp_path / "truncated_bag"
    with BagWriter(
        truncated, topics=[TopicInfo(topics.SENSORS, "sensor_msgs/msg/JointState")]
    ) as writer:
        writer.start_trial(1)
        writer.write(topics.SENSORS, _cdr(), 1)
        writer.end_trial("ok")
    mcap = next(truncated.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-100])
    runs = [
        (
            ["campaign", "--config", str(unknown), "--out", str(tmp_path / "o")],
            "unknown.yaml: trial.trails: unknown key",
        ),
        (
            ["campaign", "--config", str(typed), "--out", str(tmp_path / "o")],
            "typed.yaml: sensors.rate_hz: expected a number",
        ),
        (["identify", str(foreign), "--out", str(tmp_path / "o")], "foreign_bag"),
        (["identify", str(truncated), "--out", str(tmp_path / "o")], mcap.name),
    ]
    for args, message in runs:
        run = subprocess.run(
            [sys.executable, "-m", "sma_nodes.cli", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert run.returncode == 2 and message in run.stderr and "Traceback" not in run.stderr, (
            args,
            run.stderr,
        )
    fault_tally["bad inputs rejected"] += len(runs)


def _cdr():
    from rclpy.serialization import serialize_message

    return serialize_message(sensor_message(SampleKey("rig", 1, 0), 0, np.zeros(6)))


def test_fault_a_restarted_plant_makes_the_others_discard_the_partial_trial(fault_tally):
    graph = _rig()
    graph.start()
    try:
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(lambda: graph.plant.plant.sample > 200, 30, "the trial under way")
        # the plant "restarts": a new process would announce a fresh trial id; do it in place,
        # on the executor's thread, between two of the plant's callbacks
        forget = graph.executor.create_task(lambda: setattr(graph.plant, "info", None))
        wait_until(forget.done, 10, "the plant to forget its trial")
        assert graph.probe.call(topics.NEW_TRIAL).success
        wait_until(
            lambda: len(graph.identifier.book.discarded) == 1, 30, "the partial trial discarded"
        )
        assert "superseded" in graph.identifier.book.discarded[0][1]
        wait_until(
            lambda: len(graph.identifier.populations.get("open_loop/healthy", [])) == 1,
            60,
            "the new trial identified",
        )
    finally:
        graph.close()
    fault_tally["faults survived"] += 1
