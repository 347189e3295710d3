"""What a live viewer is shown of the rig (sma_msgs_py.topics) and how live_view reads it."""

import pytest
from foxglove import Parameter, ParameterType

from sma_msgs_py import topics
from sma_msgs_py.convert import SampleCodec, SampleKey, sample_key
from sma_nodes.bag.schema import service_definitions
from sma_nodes.nodes.live_view import _ros_value, _split_parameter, _viewer_parameter


@pytest.mark.parametrize(
    "name, default",
    [
        ("/rig/sensors", topics.SENSORS),
        ("/rig2/sensors", topics.SENSORS),
        ("/rig1/identified/structure", topics.IDENTIFIED),
        ("/clock", topics.CLOCK),
        ("/rig3/clock", topics.CLOCK),
        ("/rig1/plant/new_trial", topics.NEW_TRIAL),
        ("/rig1/other", None),
        ("/diagnostics", None),
        ("/1rig/sensors", None),
    ],
)
def test_default_name_maps_any_rig_to_the_default_rig(name, default):
    assert topics.default_name(name) == default


def test_viewer_topics_are_the_rig_topics_of_every_rig_and_diagnostics():
    assert topics.viewer_topic("/rig7/sensors", "sensor_msgs/msg/JointState")
    assert topics.viewer_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
    assert not topics.viewer_topic("/rig7/sensors", "std_msgs/msg/String")  # not the rig's type
    assert not topics.viewer_topic("/rig/identifier/records", "std_msgs/msg/String")
    assert not topics.viewer_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")


def test_sample_streams_are_taken_best_effort_and_state_as_recorded():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    assert topics.viewer_qos("/rig2/sensors").reliability == ReliabilityPolicy.BEST_EFFORT
    assert topics.viewer_qos("/rig2/accelerations").reliability == ReliabilityPolicy.BEST_EFFORT
    kept = topics.viewer_qos("/rig2/damage_report")
    assert kept.durability == DurabilityPolicy.TRANSIENT_LOCAL and kept.depth >= 1
    assert set(topics.VIEWER_KEPT) <= set(topics.TOPIC_TYPES)


def test_viewer_services_are_the_triggers_and_the_replay_controls():
    trigger = "std_srvs/srv/Trigger"
    assert topics.viewer_service("/rig1/plant/new_trial", trigger)
    assert topics.viewer_service("/rig/identifier/design_gain", trigger)
    assert topics.viewer_service("/bag_replay/play_next", trigger)
    assert topics.viewer_service("/replays/bag_replay/pause", trigger)
    assert not topics.viewer_service("/rig1/plant/new_trial", "std_srvs/srv/SetBool")
    assert not topics.viewer_service("/rig/plant_simulator/get_parameters", trigger)


def test_sample_key_reads_the_key_of_any_sample_without_decoding_it():
    codec = SampleCodec(3, "sensor")
    key = SampleKey("rig2", 17, 4096)
    assert sample_key(codec.encode(key, 123, [0.0] * 6)) == key
    assert sample_key(b"\x00\x01\x00\x00" + bytes(20)) is None  # an empty frame_id: no key


def test_service_definitions_split_the_srv_file():
    request, response = service_definitions("std_srvs/srv/Trigger")
    assert request.strip() == ""
    assert "bool success" in response and "string message" in response


def test_parameters_keep_their_node_and_type():
    assert _split_parameter("/rig/plant_simulator.trial.samples") == (
        "/rig/plant_simulator",
        "trial.samples",
    )
    with pytest.raises(ValueError, match="<node>.<parameter>"):
        _split_parameter("trial.samples")
    whole = _viewer_parameter("/rig/plant_simulator.structure.mass", 1.0)
    assert whole.type == ParameterType.Float64 and whole.get_value() == 1.0
    assert _ros_value(Parameter("x", value=2, type=ParameterType.Float64)) == 2.0
    assert isinstance(_ros_value(Parameter("x", value=2, type=ParameterType.Float64)), float)
    assert _ros_value(Parameter("x", value=[1, 2], type=ParameterType.Float64Array)) == [1.0, 2.0]
    assert _viewer_parameter("/n.mode", "lockstep").get_value() == "lockstep"
