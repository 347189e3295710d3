"""The sample codec against rclpy's own serialization and an independent CDR reader (rosbags)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from sma_msgs_py.convert import (
    MessageError,
    SampleCodec,
    SampleKey,
    acceleration_channels,
    acceleration_message,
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


# layouts (issue 27): the displacements and velocities of a channel list in the JointState, NaN on a
# mass without such a sensor; the accelerations in their own JointTrajectory
LAYOUTS = [
    ((1, 2, 3), ((1, "acceleration"), (2, "acceleration"), (3, "acceleration")), (3,)),
    ((1, 2, 3), ((1, "displacement"), (2, "displacement"), (3, "acceleration")), (1, 2, 3)),
    ((1, 2, 3), ((3, "velocity"), (1, "displacement"), (2, "acceleration")), (1, 2)),
]


def _same_joint_state(a, b):
    """Equal JointStates, NaN equal to NaN (``==`` on messages says NaN != NaN)."""
    assert a.header == b.header and list(a.name) == list(b.name)
    for array in ("position", "velocity", "effort"):
        np.testing.assert_array_equal(getattr(a, array), getattr(b, array), err_msg=array)


@pytest.mark.parametrize("masses, channels, actuators", LAYOUTS)
def test_a_layout_s_samples_read_back_with_rclpy_and_rosbags(masses, channels, actuators):
    from sma_msgs_py.convert import (
        acceleration_channels,
        acceleration_message,
        joint_channels,
        merge_channels,
        read_accelerations,
    )

    dofs = len(masses)
    rng = np.random.default_rng(5)
    measured = rng.standard_normal(len(channels))
    joint, accel = joint_channels(channels), acceleration_channels(channels)
    key, stamp = SampleKey("rig", 17, 3), 600_000_000
    for rig in RIGS:
        key = SampleKey(rig, 17, 3)
        data = SampleCodec(dofs, "sensor", channels).encode(key, stamp, measured[list(joint)])
        msg = sensor_message(key, stamp, measured[list(joint)], dofs, channels)
        _same_joint_state(deserialize_message(data, JointState), msg)
        decoded = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")
        for array, kind in (("position", "displacement"), ("velocity", "velocity")):
            expected = np.full(dofs, np.nan)
            for i, (dof, k) in enumerate(channels):
                if k == kind:
                    expected[dof - 1] = measured[i]
            if np.isnan(expected).all():
                assert len(getattr(decoded, array)) == 0, array
            else:
                np.testing.assert_array_equal(getattr(decoded, array), expected)
        assert len(decoded.effort) == 0
        back = read_sensor(data, dofs, channels)
        assert back.key == key and back.stamp_ns == stamp
        np.testing.assert_array_equal(back.values, measured[list(joint)])
        np.testing.assert_array_equal(read_sensor(msg, dofs, channels).values, back.values)

    acc = acceleration_message(key, stamp, measured[list(accel)], dofs, channels)
    from sma_nodes.bag.cdr import length_function
    from sma_nodes.bag.schema import full_text

    cdr = serialize_message(acc)  # as DDS sends it: its exact length (rmw_fastrtps pads the buffer)
    trajectory = "trajectory_msgs/msg/JointTrajectory"
    cdr = cdr[: length_function(trajectory, full_text(trajectory))(cdr)]
    other = TYPESTORE.deserialize_cdr(cdr, "trajectory_msgs/msg/JointTrajectory")
    assert other.header.frame_id == key.encode() and list(other.joint_names) == ["m1", "m2", "m3"]
    (point,) = other.points
    assert len(point.positions) == len(point.velocities) == len(point.effort) == 0
    for i in accel:
        assert point.accelerations[channels[i][0] - 1] == measured[i]
    assert sum(np.isnan(point.accelerations)) == dofs - len(accel)
    read_back = read_accelerations(cdr, dofs, channels)
    assert read_back.key == key and read_back.stamp_ns == stamp
    np.testing.assert_array_equal(merge_channels(channels, back.values, read_back.values), measured)

    forces = rng.standard_normal(len(actuators))
    data = SampleCodec(dofs, "force", actuators).encode(key, stamp, forces)
    effort = np.asarray(TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState").effort)
    np.testing.assert_array_equal(effort[[d - 1 for d in actuators]], forces)
    assert np.isnan(np.delete(effort, [d - 1 for d in actuators])).all()
    np.testing.assert_array_equal(read_force(data, dofs, actuators).values, forces)
    _same_joint_state(
        deserialize_message(data, JointState), force_message(key, stamp, forces, dofs, actuators)
    )


def test_a_layout_s_sample_with_a_number_where_it_has_no_sensor_is_refused():
    from sma_msgs_py.convert import acceleration_message, read_accelerations

    channels = ((1, "displacement"), (3, "acceleration"))
    msg = sensor_message(SampleKey("rig", 1, 0), 0, [0.5], 3, channels)
    msg.position[1] = 0.25  # mass 2 has no displacement sensor
    with pytest.raises(MessageError, match=r"position\[1\] holds 0.25") as raised:
        read_sensor(msg, 3, channels)
    assert raised.value.kind == "layout"
    with pytest.raises(MessageError, match="layout"):
        SampleCodec(3, "sensor", channels).decode(serialize_message(msg))
    acc = acceleration_message(SampleKey("rig", 1, 0), 0, [1.5], 3, channels)
    acc.points[0].accelerations[0] = 2.0
    with pytest.raises(MessageError, match="masses without an accelerometer"):
        read_accelerations(acc, 3, channels)
    acc.points[0].accelerations = [np.nan, np.nan, np.nan]
    with pytest.raises(MessageError, match="NaN or inf") as raised:
        read_accelerations(acc, 3, channels)
    assert raised.value.kind == "non_finite"


@pytest.mark.parametrize(
    "channels",
    [
        ((1, "acceleration"), (2, "acceleration"), (3, "acceleration")),
        ((1, "displacement"), (2, "acceleration"), (3, "velocity")),
    ],
)
def test_the_acceleration_codec_reads_what_the_message_builder_writes(channels):
    """The codec's fast path reads rclpy's bytes of acceleration_message (padding and all) as the
    message reader does, and its own bytes deserialize to that message."""
    accelerometers = len(acceleration_channels(channels))
    key, stamp, values = (
        SampleKey("rig7", 12, 345),
        1_234_567_890_123,
        np.arange(accelerometers) + 0.5,
    )
    msg = acceleration_message(key, stamp, values, 3, channels)
    codec = SampleCodec(3, "acceleration", channels)
    fast = codec._decode_fast(serialize_message(msg))
    assert fast is not None and fast.key == key and fast.stamp_ns == stamp
    np.testing.assert_array_equal(fast.values, values)
    again = deserialize_message(codec.encode(key, stamp, values), JointTrajectory)
    assert again.header == msg.header and again.joint_names == msg.joint_names
    np.testing.assert_array_equal(
        again.points[0].accelerations, msg.points[0].accelerations
    )  # NaN where no accelerometer, equal as arrays
    with pytest.raises(MessageError, match="non_finite|NaN"):
        codec.decode(
            serialize_message(acceleration_message(key, stamp, values * np.nan, 3, channels))
        )
