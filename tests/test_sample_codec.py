"""The sample codec against rclpy's own serialization and an independent CDR reader (rosbags)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from sma_msgs_py.convert import (
    MessageError,
    SampleCodec,
    SampleKey,
    force_message,
    joint_count,
    read_force,
    read_sensor,
    sensor_message,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# rig ids of every length modulo 8: every padding phase of the fields after frame_id
RIGS = ["r", "ab", "rig", "rig1", "bench", "bench-", "bench-a", "bench-ab"]


def _message(kind, key, stamp_ns, values):
    return (sensor_message if kind == "sensor" else force_message)(key, stamp_ns, values)


@pytest.mark.parametrize("dofs", [1, 2, 3, 6])
@pytest.mark.parametrize("kind", ["sensor", "force"])
def test_encoded_bytes_are_the_message_for_rclpy_and_rosbags(dofs, kind):
    rng = np.random.default_rng(dofs)
    codec = SampleCodec(dofs, kind)
    for rig in RIGS:
        key, stamp = SampleKey(rig, 1734220000123, 4567), 123_456_789_012_345
        values = rng.standard_normal(2 * dofs if kind == "sensor" else dofs)
        data = codec.encode(key, stamp, values)
        assert deserialize_message(data, JointState) == _message(kind, key, stamp, values)
        decoded = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")
        assert decoded.header.frame_id == key.encode() and list(decoded.name) == [
            f"m{i + 1}" for i in range(dofs)
        ]
        stored = (
            np.concatenate([decoded.position, decoded.velocity])
            if kind == "sensor"
            else decoded.effort
        )
        np.testing.assert_array_equal(stored, values)
        assert joint_count(data) == dofs


@pytest.mark.parametrize("kind", ["sensor", "force"])
def test_decoding_rclpy_bytes_equals_reading_the_message(kind):
    rng = np.random.default_rng(1)
    read = read_sensor if kind == "sensor" else read_force
    for dofs in (1, 3, 5):
        for rig in RIGS:
            values = rng.standard_normal(2 * dofs if kind == "sensor" else dofs)
            msg = _message(kind, SampleKey(rig, 7, 11), 3_000_000_001, values)
            data = serialize_message(msg)  # rmw_fastrtps leaves its padding dirty
            fast, slow = read(data, dofs), read(msg, dofs)
            assert (fast.key, fast.stamp_ns) == (slow.key, slow.stamp_ns)
            np.testing.assert_array_equal(fast.values, slow.values)


def _bad_messages():
    good = sensor_message(SampleKey("rig", 1, 2), 5, np.arange(6.0))
    names = sensor_message(SampleKey("rig", 1, 2), 5, np.arange(6.0))
    names.name = ["m1", "m2", "x3"]
    short = sensor_message(SampleKey("rig", 1, 2), 5, np.arange(6.0))
    short.velocity = [1.0, 2.0]
    nan = sensor_message(SampleKey("rig", 1, 2), 5, [0.0, np.nan, 0.0, 0.0, 0.0, 0.0])
    key = sensor_message(SampleKey("rig", 1, 2), 5, np.arange(6.0))
    key.header.frame_id = "rig/one/2"
    return {"names": names, "length": short, "non_finite": nan, "key": key}, good


def test_malformed_bytes_are_refused_as_the_message_readers_refuse_them():
    bad, good = _bad_messages()
    for kind, msg in bad.items():
        with pytest.raises(MessageError) as from_message:
            read_sensor(msg, 3)
        with pytest.raises(MessageError) as from_bytes:
            read_sensor(serialize_message(msg), 3)
        assert from_bytes.value.kind == from_message.value.kind == kind
        assert str(from_bytes.value) == str(from_message.value)
    # a sensor message is not a force message, and bytes that are no JointState say so
    with pytest.raises(MessageError, match="effort has 0 entries"):
        read_force(serialize_message(good), 3)
    with pytest.raises(MessageError) as garbage:
        read_sensor(b"\x00\x01\x00\x00\xff\xff\xff\xff", 3)
    assert garbage.value.kind == "cdr"
