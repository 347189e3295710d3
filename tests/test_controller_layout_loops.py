"""The controller runs the layout loops: a gain shaped by the mode and the rig's layout, refused
with one line otherwise, and an accelerometer loop answering a sample once both its messages are
in, in either order, each unpaired message counted."""

import dataclasses

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from sma_msgs_py.convert import (
    SampleCodec,
    SampleKey,
    TrialInfo,
    acceleration_message,
    read_force,
    trial_message,
)
from sma_nodes.core.dynamics.controller import compensated_gain
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.trial_setup import make_controller
from sma_nodes.core.support.errors import SmaError
from sma_nodes.nodes.sma_controller import SmaController

ACCELEROMETERS = "1:acceleration,2:acceleration,3:acceleration"
CHANNELS = ((1, "acceleration"), (2, "acceleration"), (3, "acceleration"))
LAYOUT = [
    Parameter("sensors.channels", value=ACCELEROMETERS),
    Parameter("actuators.dofs", value=[3]),
]
INFO = TrialInfo(
    "rig", 7, "healthy", 2, 9, 100, 5.0, "every_channel/healthy", "running", 3, 0,
    sensors=ACCELEROMETERS, actuators="3",
)  # fmt: skip
#: every_channel on one actuator at mass 3: F on the three accelerometers, compensated
GAIN = compensated_gain(np.array([[0.0, 0.0, 1.02]]), np.array([[0.0], [0.0], [1.0]]))
CONFIG = CampaignConfig().replace(
    trial={"seed": 9}, sensors={"channels": [list(c) for c in CHANNELS]}, actuators={"dofs": [3]}
)


def _controller(rclpy_context, mode="every_channel", gain=GAIN, layout=LAYOUT):
    parameters = [*layout, Parameter("mode", value=mode)]
    if gain is not None:
        parameters.append(Parameter("gain", value=np.ravel(gain).tolist()))
    node = SmaController(context=rclpy_context, parameter_overrides=parameters)
    sent = []
    node._command_pub.publish = lambda data: sent.append(("command", data))
    node._excitation_pub.publish = lambda data: sent.append(("excitation", data))
    return node, sent


def _accelerations(key, values):
    return serialize_message(
        acceleration_message(key, key.index * 200_000_000, values, 3, CHANNELS)
    )


def _sensors(key):
    return SampleCodec(3, "sensor", CHANNELS).encode(key, key.index * 200_000_000, [])


@pytest.mark.parametrize(
    "values, needed",
    [
        ([1.0, 2.0], "3 finite values \\(1 x 3\\) or 4 finite values \\(1 x 4\\)"),
        ([1.0] * 4 + [np.nan], "3 .* or 4 "),
    ],
)
def test_a_gain_of_the_wrong_shape_is_refused_with_one_line(rclpy_context, values, needed):
    with pytest.raises(SmaError, match=f"^a every_channel gain needs {needed}.*got") as refused:
        _controller(rclpy_context, gain=values)
    assert "\n" not in str(refused.value)
    controller, _ = _controller(rclpy_context)
    try:
        result = controller.set_parameters([Parameter("gain", value=[0.5] * 6)])[0]
        assert not result.successful and "\n" not in result.reason
        assert (
            result.reason
            == "a every_channel gain needs 3 finite values (1 x 3) or 4 finite values (1 x 4), got 6"
        )
        np.testing.assert_array_equal(controller.gain, GAIN)  # the old gain stays
    finally:
        controller.destroy_node()


def test_only_a_loop_feeding_back_accelerometers_reads_them(rclpy_context):
    for mode, gain, reads in [
        ("open_loop", None, False),
        ("every_channel", np.zeros((1, 3)), False),  # no column on an accelerometer
        ("every_channel", GAIN, True),
    ]:
        controller, _ = _controller(rclpy_context, mode, gain)
        try:
            assert (controller._acceleration_input is not None) == reads, mode
        finally:
            controller.destroy_node()


def test_a_trial_whose_layout_the_gain_does_not_fit_is_refused_with_one_line(rclpy_context):
    controller, sent = _controller(rclpy_context)
    try:
        info = dataclasses.replace(INFO, actuators="2,3")  # two actuators: a 1 x 4 gain fits not
        controller._on_trial(trial_message(info, 0))
        assert controller.rejected.counts == {"layout": 1} and controller.stepper is None
        controller._on_sensor(_sensors(SampleKey("rig", 7, 0)))
        assert controller.rejected.counts == {"layout": 2} and sent == []
    finally:
        controller.destroy_node()


def test_each_sample_is_answered_once_both_messages_are_in_in_either_order(rclpy_context):
    controller, sent = _controller(rclpy_context)
    offline = make_controller(CONFIG, "every_channel", GAIN, "healthy", 2)
    try:
        controller._on_trial(trial_message(INFO, 0))
        readings = np.random.default_rng(3).standard_normal((4, 3))
        for index, accelerations in enumerate(readings):
            key = SampleKey("rig", 7, index)
            messages = [(controller._on_sensor, _sensors(key))]
            messages.insert(
                index % 2, (controller._on_accelerations, _accelerations(key, accelerations))
            )
            messages[0][0](messages[0][1])
            assert len(sent) == 2 * index  # one of the two: not answered yet
            messages[1][0](messages[1][1])
            u_c, u = offline.command(accelerations)
            (_, command), (_, excitation) = sent[-2:]
            np.testing.assert_array_equal(read_force(command, 3, (3,)).values, u)
            np.testing.assert_array_equal(read_force(excitation, 3, (3,)).values, u_c)
        assert controller.rejected.counts == {}
        # a second copy of either message: refused, never answered twice
        controller._on_accelerations(_accelerations(SampleKey("rig", 7, 3), readings[3]))
        assert controller.rejected.counts == {"duplicate": 1} and len(sent) == 8
    finally:
        controller.destroy_node()


def test_a_message_whose_partner_never_comes_is_counted(rclpy_context):
    controller, sent = _controller(rclpy_context)
    try:
        controller._on_trial(trial_message(INFO, 0))
        controller._on_sensor(_sensors(SampleKey("rig", 7, 0)))  # its accelerations are lost
        for stream in (controller._on_sensor, controller._on_accelerations):
            key = SampleKey("rig", 7, 1)
            stream(
                _sensors(key) if stream == controller._on_sensor else _accelerations(key, [0.0] * 3)
            )
        assert controller.rejected.counts == {"unpaired": 1} and len(sent) == 2  # 1 answered
        controller._on_accelerations(_accelerations(SampleKey("rig", 7, 2), [0.0] * 3))
        controller._on_trial(trial_message(dataclasses.replace(INFO, state="aborted"), 0))
        assert controller.rejected.counts == {"unpaired": 2}
    finally:
        controller.destroy_node()


def test_a_message_before_its_announcement_waits_and_is_paired(rclpy_context):
    controller, sent = _controller(rclpy_context)
    try:
        key = SampleKey("rig", 7, 0)
        controller._on_accelerations(_accelerations(key, [0.1, 0.2, 0.3]))
        controller._on_trial(trial_message(INFO, 0))
        controller._on_sensor(_sensors(key))
        assert controller.rejected.counts == {} and [kind for kind, _ in sent] == [
            "command",
            "excitation",
        ]
    finally:
        controller.destroy_node()


def test_today_s_modes_on_a_layout_are_refused_naming_the_layout_loops(rclpy_context):
    controller, _ = _controller(rclpy_context, "position", [0.0] * 9, layout=[])
    try:
        reasons = []
        controller.rejected = lambda kind, reason, trial=None: reasons.append((kind, reason))
        controller._on_trial(trial_message(INFO, 0))
        ((kind, reason),) = reasons
        assert kind == "layout" and reason.endswith(
            "open_loop or every_channel or displacement_channels"
        )
    finally:
        controller.destroy_node()
