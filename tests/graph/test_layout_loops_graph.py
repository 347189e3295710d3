"""The layout loop every_channel on the three nodes in one process, lockstep: the controller pairs
each sample's accelerations with its sensors and answers with the compensated gain, and what the
graph produces equals the offline stepper trial number for number, its identification too; the
trial's bag holds that gain and re-identifies to the live result."""

import dataclasses

import numpy as np
import pytest
from trajectory_msgs.msg import JointTrajectory

from sma_msgs_py import topics
from sma_msgs_py.convert import (
    acceleration_channels,
    joint_channels,
    read_accelerations,
    read_force,
    read_matrices,
    read_sensor,
)
from sma_nodes.bag import open_bag
from sma_nodes.core.control.layout_design import design_layout_gain
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import run_population_trial
from sma_nodes.core.experiment.trial_setup import (
    make_controller,
    make_plant,
    noise_levels,
    nominal_structure,
)
from sma_nodes.identifier.offline import identify_bag
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.parameters import CHANNELS
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from .harness import SAMPLE_STREAMS, InProcessGraph, Probe, run_trials, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES, SEED, LABEL = 1500, 11, "every_channel/healthy"
LAYOUTS = {
    "accelerometers, one actuator": ([[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]], [3]),
    "mixed, every actuator": ([[1, "displacement"], [2, "acceleration"], [3, "velocity"]], None),
}  # fmt: skip


def _close(got, expected):
    """Equal to ~1e-12 of the expected's norm (the graph and the offline stepper run one code)."""
    got, expected = np.asarray(got), np.asarray(expected)
    assert got.shape == expected.shape
    assert np.linalg.norm(got - expected) <= 1e-12 * np.linalg.norm(expected)


@pytest.mark.parametrize("name", LAYOUTS)
def test_every_channel_through_the_graph_equals_the_offline_stepper(tmp_path, name):
    channels, actuators = LAYOUTS[name]
    config = CampaignConfig().replace(
        trial={"samples": SAMPLES, "seed": SEED},
        sensors={"channels": channels},
        actuators={"dofs": actuators},
    )
    layout = config.layout
    design = design_layout_gain(
        dataclasses.replace(nominal_structure(config), B=layout.input_matrix()),
        config.dt,
        layout,
        "every_channel",
        config.control.target_stiffness_fraction,
        mass_factor=2.0,
        nearest=True,
    )
    gain = design.controller_gain
    assert gain.shape == (layout.inputs, layout.outputs + layout.inputs)  # compensated
    noise = noise_levels(config, "every_channel", gain)
    rig_layout = {CHANNELS: ",".join(f"{d}:{k}" for d, k in channels)}
    if actuators is not None:
        rig_layout["actuators.dofs"] = actuators
    common = {"trial.samples": SAMPLES, "trial.seed": SEED, **rig_layout}
    graph = InProcessGraph()
    plant = graph.add(
        PlantSimulator,
        {
            **common,
            "measurement_noise_std": noise[0].tolist(),
            "process_noise_std": noise[1].tolist(),
        },
    )
    controller = graph.add(
        SmaController, {**common, "mode": "every_channel", "gain": gain.ravel().tolist()}
    )
    identifier = graph.add(Identifier, {**rig_layout, "record_dir": str(tmp_path / "bags")})
    probe = graph.add(
        Probe,
        subscriptions=SAMPLE_STREAMS + [(JointTrajectory, topics.ACCELERATIONS, topics.STREAM_QOS)],
    )
    graph.start()
    try:
        # the plant's writer must have matched the controller's reader of the accelerations
        # (and the identifier's, the probe's), and the identifier must know the active gain
        wait_until(
            lambda: (
                probe.matched(
                    [topics.SENSORS, topics.ACTUATOR, topics.EXCITATION, topics.ACCELERATIONS]
                )
                and plant._acceleration_pub.get_subscription_count() >= 3
                and plant._sensor_pub.get_subscription_count() >= 3
                and controller._command_pub.get_subscription_count() >= 3
                and identifier.book.gain[0] == "every_channel"
            ),
            20,
            "the rig to connect",
        )
        run_trials(probe, plant, LABEL, "healthy", [0])
        wait_until(lambda: len(identifier.populations.get(LABEL, [])) == 1, 120, "identified")
        assert controller.rejected.counts == {}
        received = probe.received
        accelerations = [
            read_accelerations(m, 3, layout.channels) for _, m in received[topics.ACCELERATIONS]
        ]
        sensors = [read_sensor(m, 3, layout.channels) for _, m in received[topics.SENSORS]]
        assert [s.key.index for s in accelerations] == list(range(SAMPLES))
        assert [s.key for s in sensors] == [s.key for s in accelerations]
        forces = {
            topic: [read_force(m, 3, layout.actuators).values for _, m in received[topic]]
            for topic in (topics.ACTUATOR, topics.EXCITATION)
        }
        # the offline stepper simulation of the same trial
        _, offline_plant = make_plant(config, "healthy", 0, *noise)
        record = simulate_trial(
            offline_plant,
            make_controller(config, "every_channel", gain, "healthy", 0),
            SAMPLES,
            "stepper",
        )[0]
        _close(
            [s.values for s in accelerations],
            record.measured[:, list(acceleration_channels(layout.channels))],
        )
        if joint_channels(layout.channels):
            _close(
                [s.values for s in sensors],
                record.measured[:, list(joint_channels(layout.channels))],
            )
        _close(forces[topics.ACTUATOR], record.command)
        _close(forces[topics.EXCITATION], record.excitation)
        assert np.abs(record.command - record.excitation).max() > 1e-3  # the loop does feed back
        ((info, result),) = identifier.populations[LABEL]
        offline = run_population_trial(
            config, "every_channel", gain, "healthy", 0, noise, simulation="stepper"
        )
        assert result.quality == offline.quality != "failed", result.note
        for matrix in ("M", "D", "K", "K_true"):
            _close(getattr(result, matrix), getattr(offline, matrix))
        print(name, f"identified {result.quality}, K {np.diag(result.K).round(4).tolist()}")
    finally:
        graph.close()
    # the bag holds the compensated gain the trial ran, and gives the live result again
    bag_path = tmp_path / "bags" / f"campaign__{LABEL.replace('/', '_')}"
    bag = open_bag(bag_path)
    gains = [
        read_matrices(bag.decode(m))
        for m in bag.messages(topics=[topics.in_rig(topics.ACTIVE_GAIN, "rig")])
    ]
    assert gains and gains[-1][0] == "gain/every_channel"
    np.testing.assert_array_equal(gains[-1][1]["F"], gain)
    _, ((_, again),) = identify_bag(bag_path, config)
    for matrix in ("M", "D", "K", "K_true"):
        np.testing.assert_array_equal(getattr(again, matrix), getattr(result, matrix))
