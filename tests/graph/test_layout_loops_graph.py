"""The layout loop every_channel on the three nodes in one process, lockstep: the controller pairs
each sample's accelerations with its sensors and answers with the compensated gain, and what the
graph produces equals the offline stepper trial number for number, its identification too; the
trial's bag holds that gain and re-identifies to the live result. The identifier designs that loop
from the layout's own design trials, and the controller runs it from the topic."""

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
from sma_nodes.core.experiment.offline_campaign import design_loop, run_population_trial
from sma_nodes.core.experiment.results import average_model, design_summary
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


def _identified_as_offline(live, config, gain, noise):
    """The graph's identification of healthy trial 0 equals the offline stepper trial's."""
    offline = run_population_trial(
        config, "every_channel", gain, "healthy", 0, noise, simulation="stepper"
    )
    assert live.quality == offline.quality != "failed", live.note
    for matrix in ("M", "D", "K", "K_true"):
        _close(getattr(live, matrix), getattr(offline, matrix))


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
        ((_, result),) = identifier.populations[LABEL]
        _identified_as_offline(result, config, gain, noise)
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


def test_the_identifier_designs_every_channel_and_the_controller_runs_it_from_the_topic(tmp_path):
    channels, actuators = LAYOUTS["accelerometers, one actuator"]
    config = CampaignConfig().replace(
        trial={"samples": SAMPLES, "seed": SEED},
        sensors={"channels": channels},
        actuators={"dofs": actuators},
        control={"target_mass_factor": 2.0},  # accelerometers alone assign M only
    )
    layout = config.layout
    rig_layout = {CHANNELS: ",".join(f"{d}:{k}" for d, k in channels), "actuators.dofs": actuators}
    common = {"trial.samples": SAMPLES, "trial.seed": SEED, **rig_layout}
    graph = InProcessGraph()
    plant = graph.add(PlantSimulator, common)
    controller = graph.add(SmaController, common)
    identifier = graph.add(
        Identifier,
        {**rig_layout, "design_mode": "every_channel", "control.target_mass_factor": 2.0},
    )
    probe = graph.add(Probe, subscriptions=SAMPLE_STREAMS)
    graph.start()
    try:
        wait_until(
            lambda: (
                probe.matched([topics.SENSORS, topics.ACTUATOR, topics.EXCITATION])
                and plant._acceleration_pub.get_subscription_count() >= 1  # the identifier
                and plant._sensor_pub.get_subscription_count() >= 3
            ),
            20,
            "the rig to connect",
        )
        open_noise = noise_levels(config, "open_loop", None)
        noise = {"measurement_noise_std": open_noise[0].tolist()}
        noise["process_noise_std"] = open_noise[1].tolist()
        run_trials(probe, plant, "design", "design", [0, 1], **noise)
        wait_until(lambda: len(identifier.populations.get("design", [])) == 2, 120, "identified")
        response = probe.call(topics.DESIGN_GAIN)
        assert response.success, response.message
        assert response.message.startswith("every_channel gain from 2 trials")
        # the one design rule of campaigns, on the model the identifier averaged
        model = average_model([r for _, r in identifier.populations["design"] if r.ok])
        expected = design_loop(model, config.dt, layout, "every_channel", config.control)
        gain = expected.controller_gain
        assert gain.shape == (layout.inputs, layout.outputs + layout.inputs)  # compensated
        assert np.abs(gain).max() > 1e-3  # it doubles the mass at the actuator
        np.testing.assert_array_equal(identifier.design.controller_gain, gain)

        wait_until(
            lambda: controller.designed_mode == "every_channel", 10, "the designed gain to arrive"
        )
        result = probe.set_remote("sma_controller", mode="every_channel", gain_source="topic")
        assert result.successful, result.reason
        np.testing.assert_array_equal(controller.gain, gain)
        wait_until(
            lambda: plant._acceleration_pub.get_subscription_count() >= 2,  # and the controller
            20,
            "the controller to read the accelerations",
        )
        closed = noise_levels(config, "every_channel", gain)
        noise = {"measurement_noise_std": closed[0].tolist()}
        noise["process_noise_std"] = closed[1].tolist()
        run_trials(probe, plant, LABEL, "healthy", [0], **noise)
        wait_until(lambda: len(identifier.populations.get(LABEL, [])) == 1, 120, "identified")
        assert controller.rejected.counts == {}
        ((_, live),) = identifier.populations[LABEL]
        _identified_as_offline(live, config, gain, closed)
        print(design_summary(expected), f"K {np.diag(live.K).round(4).tolist()}")
    finally:
        graph.close()
