"""A layout with accelerometers and one actuator on the three nodes in one process, lockstep and
realtime: the messages on /rig/accelerations are the offline plant's readings, and the identifier
takes the layout from the announcement (issue 27 item 5)."""

import numpy as np
import pytest
from trajectory_msgs.msg import JointTrajectory

from sma_msgs_py import topics
from sma_msgs_py.convert import acceleration_channels, read_accelerations, read_force, read_sensor
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import run_population_trial
from sma_nodes.core.experiment.trial_setup import make_controller, make_plant, noise_levels
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from .harness import SAMPLE_STREAMS, InProcessGraph, Probe, run_trials, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES, SEED = 1500, 11
CHANNELS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]
CONFIG = CampaignConfig().replace(
    trial={"samples": SAMPLES, "seed": SEED},
    sensors={"channels": CHANNELS},
    actuators={"dofs": [3]},
)
LAYOUT = {"sensors.channels": "1:acceleration,2:acceleration,3:acceleration", "actuators.dofs": [3]}


def _rig(samples=SAMPLES, layout=LAYOUT, **plant):
    common = {"trial.samples": samples, "trial.seed": SEED}
    graph = InProcessGraph()
    graph.plant = graph.add(PlantSimulator, {**common, **layout, **plant})
    graph.controller = graph.add(SmaController, {**common, **layout})
    graph.identifier = graph.add(Identifier, layout)
    graph.probe = graph.add(
        Probe,
        subscriptions=SAMPLE_STREAMS + [(JointTrajectory, topics.ACCELERATIONS, topics.STREAM_QOS)],
    )
    graph.start()
    # a layout without accelerometers has no writer of their readings
    accelerometers = "acceleration" in layout["sensors.channels"]
    wanted = [topics.SENSORS, topics.ACTUATOR] + [topics.ACCELERATIONS] * accelerometers
    wait_until(
        lambda: graph.probe.matched(wanted),
        20,
        "the probe to match the rig",
    )
    return graph


def _wait_identified(rig, label, count):
    wait_until(
        lambda: len(rig.identifier.populations.get(label, [])) == count, 120, f"{label} identified"
    )


def test_lockstep_accelerometers_one_actuator_equal_the_offline_plant_and_result():
    rig = _rig()
    try:
        run_trials(rig.probe, rig.plant, "open_loop/healthy", "healthy", [0])
        _wait_identified(rig, "open_loop/healthy", 1)
        layout = CONFIG.layout
        channels = layout.channels
        received = [
            read_accelerations(m, 3, channels) for _, m in rig.probe.received[topics.ACCELERATIONS]
        ]
        assert [s.key.index for s in received] == list(range(SAMPLES))
        sensors = [read_sensor(m, 3, channels) for _, m in rig.probe.received[topics.SENSORS]]
        assert [s.key for s in sensors] == [s.key for s in received]
        assert all(s.values.size == 0 for s in sensors)  # no displacement, no velocity sensor
        # the readings the offline plant gives, bit for bit, and the force on the one actuator
        noise = noise_levels(CONFIG, "open_loop", None)
        _, plant = make_plant(CONFIG, "healthy", 0, *noise)
        record = simulate_trial(
            plant, make_controller(CONFIG, "open_loop", None, "healthy", 0), SAMPLES, "stepper"
        )[0]
        np.testing.assert_array_equal(
            [s.values for s in received], record.measured[:, list(acceleration_channels(channels))]
        )
        commands = [read_force(m, 3, (3,)).values for _, m in rig.probe.received[topics.ACTUATOR]]
        np.testing.assert_array_equal(commands, record.command)
        ((info, result),) = rig.identifier.populations["open_loop/healthy"]
        assert (info.sensors, info.actuators) == (LAYOUT["sensors.channels"], "3")
        offline = run_population_trial(
            CONFIG, "open_loop", None, "healthy", 0, noise, simulation="stepper"
        )
        assert result.quality == offline.quality != "failed"
        for name in ("M", "D", "K"):
            np.testing.assert_array_equal(getattr(result, name), getattr(offline, name))
    finally:
        rig.close()


def test_realtime_accelerometers_one_actuator_run_and_are_identified():
    samples = 300
    rig = _rig(samples, mode="realtime", **{"sensors.rate_hz": 25.0})
    try:
        run_trials(rig.probe, rig.plant, "open_loop/healthy", "healthy", [0])
        _wait_identified(rig, "open_loop/healthy", 1)
        channels = CONFIG.layout.channels
        received = [
            read_accelerations(m, 3, channels) for _, m in rig.probe.received[topics.ACCELERATIONS]
        ]
        assert [s.key.index for s in received] == list(range(samples))
        stamps = np.diff([s.stamp_ns for s in received])
        assert set(stamps.tolist()) == {40_000_000}  # 25 Hz sim time
        ((info, result),) = rig.identifier.populations["open_loop/healthy"]
        assert info.rate_hz == 25.0 and info.sensors == LAYOUT["sensors.channels"]
        print(
            f"realtime: {rig.plant.missed_deadlines} missed deadline(s); identified "
            f"{result.quality}"
        )
    finally:
        rig.close()


@pytest.mark.parametrize(
    "layout",
    [
        LAYOUT,
        {"sensors.channels": "1:displacement,2:displacement,3:acceleration"},
        {"sensors.channels": "1:velocity,2:velocity,3:velocity", "actuators.dofs": [1, 2]},
    ],
    ids=["accelerometers, one actuator", "mixed", "velocities, two actuators"],
)
def test_noise_free_the_graph_identifies_a_layout_to_its_truth(layout):
    noise_free = {"sensors.measurement_noise": 0.0, "sensors.process_noise": 0.0}
    rig = _rig(2000, layout, **noise_free)
    try:
        run_trials(rig.probe, rig.plant, "open_loop/healthy", "healthy", [0])
        _wait_identified(rig, "open_loop/healthy", 1)
        ((info, result),) = rig.identifier.populations["open_loop/healthy"]
        assert info.sensors == layout["sensors.channels"]
        K_true = result.K_true  # open loop: the true K; the plant's M = I, D = 0.05 K
        errors = {
            "M": np.linalg.norm(result.M - np.eye(3)) / np.sqrt(3),
            "D": np.linalg.norm(result.D - 0.05 * K_true) / np.linalg.norm(0.05 * K_true),
            "K": np.linalg.norm(result.K - K_true) / np.linalg.norm(K_true),
        }
        print(layout["sensors.channels"], {k: f"{v:.1e}" for k, v in errors.items()})
        assert max(errors.values()) < 1e-9, errors
    finally:
        rig.close()
