"""Exact CDR lengths of rclpy-serialized messages (rmw_fastrtps pads them with garbage)."""

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovariance
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, MultiArrayDimension, MultiArrayLayout, String

from sma_nodes.bag.cdr import CdrError, length_function
from sma_nodes.bag.schema import message_type

MESSAGES = [
    ("sensor_msgs/msg/JointState", JointState(name=["m1", "m2", "m3"], position=[1.0, 2.0, 3.0])),
    ("sensor_msgs/msg/JointState", JointState(name=["a"] * 7, velocity=[0.5] * 7, effort=[1.0])),
    ("rosgraph_msgs/msg/Clock", Clock()),
    ("std_msgs/msg/Float64MultiArray", Float64MultiArray(data=[1.0, 2.0])),
    (
        "std_msgs/msg/Float64MultiArray",
        Float64MultiArray(
            layout=MultiArrayLayout(
                dim=[MultiArrayDimension(label="x", size=1, stride=1)], data_offset=3
            )
        ),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        DiagnosticArray(
            status=[
                DiagnosticStatus(
                    level=DiagnosticStatus.WARN,
                    name="n",
                    message="mm",
                    values=[KeyValue(key="k", value="vvv")] * 2,
                )
            ]
        ),
    ),
    ("std_msgs/msg/Empty", Empty()),
    ("std_msgs/msg/String", String(data="hello")),
    ("geometry_msgs/msg/PoseWithCovariance", PoseWithCovariance()),
]


@pytest.mark.parametrize("type_name,message", MESSAGES)
def test_length_is_exact(type_name, message):
    raw = serialize_message(message)
    length = length_function(type_name, message_type(type_name).definition)(raw)
    assert length <= len(raw)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    decoded = typestore.deserialize_cdr(raw[:length], type_name)  # rosbags is strict about length
    assert len(typestore.serialize_cdr(decoded, type_name)) == length
    assert deserialize_message(raw[:length], type(message)) == message


def test_short_or_headerless_bytes_are_refused():
    length = length_function(
        "sensor_msgs/msg/JointState", message_type("sensor_msgs/msg/JointState").definition
    )
    raw = serialize_message(JointState(name=["m1", "m2"], position=[1.0, 2.0]))
    with pytest.raises(CdrError, match="ends inside"):
        length(raw[:40])
    with pytest.raises(CdrError, match="encapsulation"):
        length(b"\x07\x07" + raw[2:])


def test_a_definition_rosbags_cannot_read_leaves_the_length_as_given():
    assert length_function("p/msg/T", "wstring text\n") is None
    assert length_function("p/msg/T", "no such definition !!\n") is None
