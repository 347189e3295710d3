"""The nodes' side of a layout (issue 27 item 5): the plant's parameters, and the controller taking
the layout from the announcement: open loop on any layout, the closed loops on today's only."""

import dataclasses

import numpy as np
import pytest
from rclpy.parameter import Parameter

from sma_msgs_py.convert import (
    SampleCodec,
    SampleKey,
    TrialInfo,
    read_force,
    read_trial,
    trial_message,
)
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.keys import config_keys
from sma_nodes.core.experiment.trial_setup import make_controller
from sma_nodes.core.support.errors import SmaError
from sma_nodes.nodes.parameters import config_value, ros_value
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

ACCELEROMETERS = "1:acceleration,2:acceleration,3:acceleration"
INFO = TrialInfo("rig", 7, "healthy", 2, 9, 100, 5.0, "open_loop/healthy", "running", 3, 0, "")
CHANNELS_KEY = next(k for k in config_keys(CampaignConfig().sensors) if k.name == "channels")


def test_the_channels_parameter_is_the_announcement_s_text():
    channels = ((1, "acceleration"), (3, "displacement"))
    assert ros_value(channels, "sensors.channels") == "1:acceleration,3:displacement"
    assert ros_value(None, "sensors.channels") == 0.0  # null, as every optional key
    assert config_value(CHANNELS_KEY, "1:acceleration,3:displacement") == [
        [1, "acceleration"],
        [3, "displacement"],
    ]
    assert config_value(CHANNELS_KEY, "") is None
    assert config_value(CHANNELS_KEY, 0.0) is None


def test_the_plant_emulates_and_declares_its_configured_layout(rclpy_context):
    plant = PlantSimulator(
        context=rclpy_context,
        parameter_overrides=[
            Parameter("sensors.channels", value=ACCELEROMETERS),
            Parameter("actuators.dofs", value=[3]),
        ],
    )
    announced = []
    try:
        plant._trial_pub.publish = announced.append
        published = {"sensors": [], "accelerations": []}
        plant._sensor_pub.publish = published["sensors"].append
        plant._acceleration_pub.publish = published["accelerations"].append
        response = plant._on_new_trial(None, type("R", (), {})())
        assert response.success, response.message
        info = read_trial(announced[0])
        assert (info.sensors, info.actuators) == (ACCELEROMETERS, "3")
        assert plant.plant.inputs == 1 and plant.plant.model.C.shape[0] == 3
        # sample 0: its JointState carries no displacement nor velocity, its accelerations three
        (sensor,) = published["sensors"]
        (acceleration,) = published["accelerations"]
        assert len(acceleration.points[0].accelerations) == 3
        assert SampleCodec(3, "sensor", info.channels).decode(sensor).values.size == 0
    finally:
        plant.destroy_node()


def test_a_bad_layout_parameter_fails_the_plant_with_one_line(rclpy_context):
    with pytest.raises(SmaError, match="sensors.channels: .*out of range 1..3"):
        PlantSimulator(
            context=rclpy_context,
            parameter_overrides=[Parameter("sensors.channels", value="4:acceleration")],
        ).destroy_node()


def _controller(rclpy_context, mode):
    parameters = [Parameter("mode", value=mode)]
    if mode != "open_loop":
        parameters.append(Parameter("gain", value=[0.0] * (9 if mode == "position" else 18)))
    node = SmaController(context=rclpy_context, parameter_overrides=parameters)
    sent = []
    node._command_pub.publish = lambda data: sent.append(("command", data))
    node._excitation_pub.publish = lambda data: sent.append(("excitation", data))
    return node, sent


def test_the_controller_answers_a_layout_s_samples_open_loop_with_its_actuators(rclpy_context):
    controller, sent = _controller(rclpy_context, "open_loop")
    try:
        info = dataclasses.replace(INFO, sensors=ACCELEROMETERS, actuators="3")
        controller._on_trial(trial_message(info, 0))
        key = SampleKey("rig", 7, 0)
        controller._on_sensor(SampleCodec(3, "sensor", info.channels).encode(key, 0, []))
        assert controller.rejected.counts == {}
        commands = dict(sent)
        command = read_force(commands["command"], 3, (3,))
        assert command.key == key and command.values.shape == (1,)
        # the excitation the offline campaign draws for this trial, on its one actuator
        config = CampaignConfig().replace(
            trial={"seed": 9},
            sensors={"channels": [list(c) for c in info.channels]},
            actuators={"dofs": [3]},
        )
        u_c, _ = make_controller(config, "open_loop", None, "healthy", 2).command(np.zeros(3))
        np.testing.assert_array_equal(read_force(commands["excitation"], 3, (3,)).values, u_c)
        np.testing.assert_array_equal(command.values, u_c)
    finally:
        controller.destroy_node()


@pytest.mark.parametrize("mode", ["position", "full_state"])
def test_a_closed_loop_refuses_a_trial_of_another_layout_with_one_line(rclpy_context, mode):
    controller, sent = _controller(rclpy_context, mode)
    try:
        info = dataclasses.replace(INFO, sensors="1:displacement,2:displacement,3:acceleration")
        controller._on_trial(trial_message(info, 0))
        assert controller.rejected.counts == {"layout": 1}
        key = SampleKey("rig", 7, 0)
        controller._on_sensor(SampleCodec(3, "sensor", info.channels).encode(key, 0, [0.0, 0.0]))
        assert controller.rejected.counts == {"layout": 2} and sent == []
        # today's layout: answered as before
        controller._on_trial(trial_message(dataclasses.replace(INFO, trial=8), 0))
        controller._on_sensor(SampleCodec(3, "sensor").encode(SampleKey("rig", 8, 0), 0, [0.0] * 6))
        assert [kind for kind, _ in sent] == ["command", "excitation"]
    finally:
        controller.destroy_node()
