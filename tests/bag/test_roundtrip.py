"""A written bag read back by rosbags, mcap / mcap-ros2-support and our own reader."""

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sma_nodes.bag import BagError, BagWriter, TopicInfo, open_bag
from sma_nodes.bag.schema import message_type

from . import (
    CUSTOM,
    JOINTS,
    TYPES,
    log_time,
    messages_per_trial,
    position,
    read_with_mcap_ros2,
    write_sample_bag,
)

TRIALS, SAMPLES = 3, 40


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("roundtrip") / "trials"
    write_sample_bag(directory, TRIALS, SAMPLES)
    return directory


def expected_counts() -> dict:
    return {
        "/rig/sensors": TRIALS * SAMPLES,
        "/clock": TRIALS * SAMPLES,
        "/rig/command": TRIALS * SAMPLES,
        "/diagnostics": TRIALS,
    }


def test_layout_is_one_file_per_trial(bag_dir):
    names = sorted(p.name for p in bag_dir.iterdir())
    assert names == ["metadata.yaml", "trials_0.mcap", "trials_1.mcap", "trials_2.mcap"]


def test_rosbags_reads_topics_counts_and_values(bag_dir):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag_dir], default_typestore=typestore) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        assert {c.topic: c.msgcount for c in reader.connections} == expected_counts()
        assert reader.message_count == TRIALS * messages_per_trial(SAMPLES)
        assert reader.start_time == log_time(0, 0)
        assert reader.end_time == log_time(TRIALS - 1, SAMPLES - 1) + 1000 + 1
        sensors = [c for c in reader.connections if c.topic == "/rig/sensors"]
        qos = sensors[0].ext.offered_qos_profiles[0]
        assert (qos.depth, qos.reliability.name, qos.durability.name) == (
            100,
            "RELIABLE",
            "VOLATILE",
        )
        diag = [c for c in reader.connections if c.topic == "/diagnostics"][0]
        assert diag.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"

        seen = {name: 0 for name in TYPES}
        last = 0
        for connection, timestamp, raw in reader.messages():
            assert timestamp >= last
            last = timestamp
            msg = reader.deserialize(raw, connection.msgtype)
            seen[connection.topic] += 1
            if connection.topic == "/rig/sensors":
                trial = int(msg.header.frame_id.removeprefix("trial"))
                k = (timestamp - log_time(trial, 0)) // (log_time(0, 1) - log_time(0, 0))
                assert list(msg.name) == JOINTS
                assert list(msg.position) == [position(trial, k, j) for j in range(3)]
                assert list(msg.velocity) == [-position(trial, k, j) for j in range(3)]
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == timestamp
            elif connection.topic == "/clock":
                assert msg.clock.sec * 10**9 + msg.clock.nanosec == timestamp
            elif connection.topic == "/rig/command":
                assert msg.layout.dim[0].label == "actuator"
                assert msg.data[1] == -msg.data[0]
            else:
                status = msg.status[0]
                assert status.name == "rig/plant" and status.hardware_id == "emulated"
                assert status.message == f"trial {status.values[0].value} running"
        assert seen == expected_counts()


@pytest.mark.parametrize("trial", range(TRIALS))
def test_each_mcap_file_reads_with_mcap_ros2_and_has_a_summary(bag_dir, trial):
    path = bag_dir / f"trials_{trial}.mcap"
    decoded = read_with_mcap_ros2(path)
    assert len(decoded) == messages_per_trial(SAMPLES)
    sensors = [(m, ros) for c, m, ros in decoded if c.topic == "/rig/sensors"]
    assert [list(ros.position) for _, ros in sensors] == [
        [position(trial, k, j) for j in range(3)] for k in range(SAMPLES)
    ]
    assert [m.log_time for m, _ in sensors] == [log_time(trial, k) for k in range(SAMPLES)]
    commands = [m for c, m, _ in decoded if c.topic == "/rig/command"]
    assert [m.publish_time for m in commands] == [log_time(trial, k) for k in range(SAMPLES)]
    first_channel, _, first = decoded[0]
    assert first_channel.topic == "/diagnostics"
    assert first.status[0].values[0].value == str(trial)

    with open(path, "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        assert header.profile == "ros2" and header.library
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == messages_per_trial(SAMPLES)
        assert summary.chunk_indexes and summary.metadata_indexes
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            t: "ros2msg" for t in TYPES.values()
        }
        for schema in summary.schemas.values():
            assert schema.data.decode() == message_type(schema.name).definition
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert (
                channel.metadata["topic_type_hash"] == message_type(TYPES[channel.topic]).type_hash
            )
            profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert isinstance(profiles, list) and isinstance(profiles[0], dict)
        records = {}
        for record in reader.iter_metadata():
            records.setdefault(record.name, []).append(record.metadata)
    rosbag2 = records["rosbag2"][-1]
    assert rosbag2["ROS_DISTRO"] == "jazzy"
    info = yaml.safe_load(rosbag2["serialized_metadata"])
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"][-1] == path.name
    assert info["files"][-1]["message_count"] == messages_per_trial(SAMPLES)
    assert info["custom_data"]["rig_bag"] == "1"
    events = [(r["event"], r["trial_id"], r["status"]) for r in records["rig_trial"]]
    assert events == [("start", str(trial), "recording"), ("end", str(trial), "ok")]
    assert records["rig_bag"][0]["campaign"] == CUSTOM["campaign"]


def test_open_bag_topics_trials_and_ordered_messages(bag_dir):
    bag = open_bag(bag_dir)
    assert {n: t.type for n, t in bag.topics.items()} == TYPES
    assert {n: t.message_count for n, t in bag.topics.items()} == expected_counts()
    assert bag.topics["/rig/sensors"].qos[0]["depth"] == 100
    assert bag.custom_data == {**CUSTOM, "rig_bag": "1"}
    assert bag.unlisted_files == []
    assert [(t.trial_id, t.status, t.label, t.message_count) for t in bag.trials] == [
        (str(i), "ok", "healthy", messages_per_trial(SAMPLES)) for i in range(TRIALS)
    ]
    assert bag.trials[1].info == {"case": "open_loop", "seed": "2005", "quality": "good"}
    assert bag.trials[2].first_log_time_ns == log_time(2, 0)

    messages = list(bag.messages())
    assert len(messages) == bag.message_count == TRIALS * messages_per_trial(SAMPLES)
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    topic, type_name, data, t, publish = messages[1]
    assert (topic, type_name, t, publish) == (
        "/rig/sensors",
        TYPES["/rig/sensors"],
        log_time(0, 0),
        t,
    )
    msg = bag.decode(messages[1])
    assert list(msg.position) == [position(0, 0, j) for j in range(3)]

    only = list(bag.messages(topics=["/rig/sensors"], trials=[1]))
    assert [m.log_time_ns for m in only] == [log_time(1, k) for k in range(SAMPLES)]
    with pytest.raises(BagError, match="/nope"):
        bag.messages(topics=["/nope"])
    with pytest.raises(BagError, match="trial 7"):
        bag.messages(trials=[7])


def test_the_writer_returns_the_trials_a_reader_finds(tmp_path):
    writer = write_sample_bag(tmp_path / "trials", trials=2, samples=5)
    read = open_bag(tmp_path / "trials").trials
    assert writer.trials == read and len(read) == 2
    assert read[1].info == {"case": "open_loop", "seed": "2005", "quality": "good"}


def test_messages_of_overlapping_files_are_merged_in_log_time(tmp_path):
    directory = tmp_path / "overlap"
    topic = TopicInfo("/clock", "rosgraph_msgs/msg/Clock")
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    with BagWriter(directory, topics=[topic], custom_data={}) as writer:
        for trial, times in enumerate([(10, 30, 50), (20, 40, 60)]):
            writer.start_trial(trial)
            for t in times:
                writer.write("/clock", serialize_message(Clock()), t)
            writer.end_trial()
    bag = open_bag(directory)
    assert [m.log_time_ns for m in bag.messages()] == [10, 20, 30, 40, 50, 60]


def test_rclpy_padding_is_trimmed_and_bad_bytes_are_refused(tmp_path):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    raw = serialize_message(JointState(name=["a", "b", "c"], position=[1.0, 2.0, 3.0]))
    writer = BagWriter(tmp_path / "b", topics=[TopicInfo("/j", "sensor_msgs/msg/JointState")])
    writer.start_trial(0)
    writer.write("/j", raw, 1)
    with pytest.raises(BagError, match="not a CDR sensor_msgs/msg/JointState"):
        writer.write("/j", raw[:30], 2)
    writer.end_trial()
    writer.close()
    (message,) = open_bag(tmp_path / "b").messages()
    typestore = get_typestore(Stores.ROS2_JAZZY)
    decoded = typestore.deserialize_cdr(message.data, "sensor_msgs/msg/JointState")
    exact = len(typestore.serialize_cdr(decoded, "sensor_msgs/msg/JointState"))
    assert len(raw) > exact  # rmw_fastrtps returns its size estimate, with a garbage tail
    assert message.data == raw[:exact]
    assert list(decoded.position) == [1.0, 2.0, 3.0]


def test_out_of_order_log_times_across_chunks_are_sorted(tmp_path):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    directory = tmp_path / "shuffled"
    times = [(37 * i) % 101 for i in range(101)]  # every time 0..100 once, shuffled
    with BagWriter(
        directory, topics=[TopicInfo("/clock", "rosgraph_msgs/msg/Clock")], chunk_size=1024
    ) as writer:
        writer.start_trial(0)
        for t in times:
            writer.write("/clock", serialize_message(Clock()), t)
        writer.end_trial()
    bag = open_bag(directory)
    assert len(bag.files[0].chunk_indexes) > 1
    assert [m.log_time_ns for m in bag.messages()] == list(range(101))
