"""What open_bag refuses (with a message naming the file), and how repair deals with damage."""

import io
import shutil

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore

from sma_nodes.bag import (
    BagError,
    BagWriter,
    CorruptBagError,
    NotARigBagError,
    TopicInfo,
    TruncatedBagError,
    open_bag,
    repair_bag,
)

from . import TOPICS, messages_per_trial, write_sample_bag

SAMPLES = 40


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pristine") / "trials"
    write_sample_bag(directory, 3, SAMPLES, chunk_size=1024)  # several chunks per file
    return directory


@pytest.fixture
def bag(pristine, tmp_path):
    directory = tmp_path / "trials"
    shutil.copytree(pristine, directory)
    return directory


def chunk_indexes(path):
    with open(path, "rb") as stream:
        return make_reader(stream).get_summary().chunk_indexes


def messages_in_chunk(path, index) -> int:
    with open(path, "rb") as stream:
        stream.seek(index.chunk_start_offset)
        raw = stream.read(index.chunk_length)
    chunk = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records))
    assert isinstance(chunk, Chunk)
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk))


def rosbags_count(directory) -> int:
    with AnyReader([directory], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return sum(
            1
            for connection, _, raw in reader.messages()
            if reader.deserialize(raw, connection.msgtype) is not None
        )


# --- not a bag, not the rig's ---------------------------------------------------


def test_a_directory_without_metadata_is_not_a_bag(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(NotARigBagError, match=f"{tmp_path} is not a bag: it has no metadata.yaml"):
        open_bag(tmp_path)
    with pytest.raises(NotARigBagError, match="no such bag directory"):
        open_bag(tmp_path / "missing")
    with pytest.raises(NotARigBagError, match="no metadata.yaml and no MCAP files of a rig bag"):
        repair_bag(tmp_path)


def test_a_yaml_that_is_not_rosbag2_metadata_is_refused(tmp_path):
    (tmp_path / "metadata.yaml").write_text("cars: [1, 2]\n")
    with pytest.raises(NotARigBagError, match="metadata.yaml is not rosbag2 metadata"):
        open_bag(tmp_path)
    (tmp_path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: [\n")
    with pytest.raises(CorruptBagError, match="metadata.yaml: not valid YAML"):
        open_bag(tmp_path)


def test_a_foreign_bag_is_refused_and_left_alone(tmp_path):
    directory = tmp_path / "foreign"
    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = RosbagsWriter(directory, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=typestore)
    String = typestore.types["std_msgs/msg/String"]
    writer.write(connection, 42, typestore.serialize_cdr(String(data="hi"), "std_msgs/msg/String"))
    writer.close()
    assert rosbags_count(directory) == 1  # a valid rosbag2 bag ...
    before = {p.name: p.read_bytes() for p in directory.iterdir()}
    with pytest.raises(NotARigBagError, match="metadata.yaml: a rosbag2 bag, but not the rig's"):
        open_bag(directory)  # ... but not the rig's
    with pytest.raises(NotARigBagError, match="not the rig's"):
        repair_bag(directory)
    assert {p.name: p.read_bytes() for p in directory.iterdir()} == before


# --- damaged files ----------------------------------------------------------------


def test_a_truncated_file_is_refused(bag):
    path = bag / "trials_1.mcap"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TruncatedBagError, match="trials_1.mcap is truncated"):
        open_bag(bag)


def test_a_file_of_garbage_is_refused(bag):
    path = bag / "trials_2.mcap"
    path.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(CorruptBagError, match="trials_2.mcap is not an MCAP file"):
        open_bag(bag)
    report = repair_bag(bag)  # not ours to delete: left alone, unlisted
    assert report.files[-1].action == "ignored" and path.exists()
    assert [t.trial_id for t in open_bag(bag).trials] == ["0", "1"]


def test_garbage_inside_a_chunk_is_refused(bag):
    path = bag / "trials_0.mcap"
    index = chunk_indexes(path)[2]
    data = bytearray(path.read_bytes())
    data[index.chunk_start_offset + 80 : index.chunk_start_offset + 120] = b"\xa5" * 40
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptBagError, match=r"trials_0.mcap: chunk 2 at byte \d+ is damaged"):
        open_bag(bag)
    unchecked = open_bag(bag, verify=False)  # the footer and summary are fine ...
    with pytest.raises(CorruptBagError, match="trials_0.mcap: message data is damaged"):
        list(unchecked.messages())  # ... the chunk CRC fails when it is read


def test_garbage_in_the_summary_is_refused(bag):
    path = bag / "trials_1.mcap"
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        start = reader.get_summary().chunk_indexes[-1].chunk_start_offset
    size = path.stat().st_size
    data = bytearray(path.read_bytes())
    data[size - 200 : size - 150] = b"\x00" * 50
    path.write_bytes(bytes(data))
    assert start < size - 200
    with pytest.raises(CorruptBagError, match="trials_1.mcap: the MCAP summary is damaged"):
        open_bag(bag)


def test_a_missing_file_and_wrong_counts_are_refused(bag):
    (bag / "trials_1.mcap").unlink()
    with pytest.raises(CorruptBagError, match="lists trials_1.mcap, which does not exist"):
        open_bag(bag)
    report = repair_bag(bag)
    assert ("trials_1.mcap", "missing") in [(f.file, f.action) for f in report.files]
    assert [t.trial_id for t in open_bag(bag).trials] == ["0", "2"]
    meta = bag / "metadata.yaml"
    meta.write_text(
        meta.read_text().replace(
            f"message_count: {messages_per_trial(SAMPLES)}", "message_count: 3", 1
        )
    )
    with pytest.raises(CorruptBagError, match="says 3"):
        open_bag(bag)
    repair_bag(bag)
    assert open_bag(bag).message_count == 2 * messages_per_trial(SAMPLES)


# --- repair of damage -------------------------------------------------------------


@pytest.mark.parametrize("fraction", [0.05, 0.3, 0.62, 0.97])
def test_repair_keeps_every_whole_chunk_of_a_cut_file(bag, fraction):
    path = bag / "trials_2.mcap"
    data = path.read_bytes()
    cut = int(len(data) * fraction)
    indexes = chunk_indexes(path)
    summary_start = indexes[-1].chunk_start_offset + indexes[-1].chunk_length
    whole = sum(
        messages_in_chunk(path, i) for i in indexes if i.chunk_start_offset + i.chunk_length <= cut
    )
    path.write_bytes(data[:cut])
    report = repair_bag(bag)
    item = report.files[-1]
    if whole == 0:
        assert item.action == "dropped" and not path.exists()
        assert open_bag(bag).custom_data["rig_dropped_trials"] == "2"
        return
    assert item.action == "rewritten" and item.message_count == whole
    assert item.status == ("ok" if cut > summary_start else "aborted")
    bag_after = open_bag(bag)
    assert bag_after.trials[-1].message_count == whole
    assert rosbags_count(bag) == 2 * messages_per_trial(SAMPLES) + whole


def test_repair_leaves_out_a_damaged_chunk(bag):
    path = bag / "trials_0.mcap"
    indexes = chunk_indexes(path)
    lost = messages_in_chunk(path, indexes[1])
    data = bytearray(path.read_bytes())
    data[indexes[1].chunk_start_offset + 70] ^= 0xFF
    path.write_bytes(bytes(data))
    report = repair_bag(bag)
    item = report.files[0]
    assert (item.action, item.chunks_damaged, item.status) == ("rewritten", 1, "damaged")
    assert item.message_count == messages_per_trial(SAMPLES) - lost
    reopened = open_bag(bag)
    assert reopened.trials[0].status == "damaged" and reopened.trials[0].repaired
    assert rosbags_count(bag) == 3 * messages_per_trial(SAMPLES) - lost


def test_a_lost_metadata_yaml_is_rebuilt_from_the_files(bag, pristine):
    (bag / "metadata.yaml").unlink()
    with pytest.raises(NotARigBagError):
        open_bag(bag)
    report = repair_bag(bag)
    assert report.metadata_rewritten
    assert [f.action for f in report.files] == ["relisted"] * 3
    assert (bag / "metadata.yaml").read_text() == (pristine / "metadata.yaml").read_text()


# --- writer misuse ----------------------------------------------------------------


def test_writer_misuse_is_refused(tmp_path):
    with pytest.raises(BagError, match="not of the form pkg/msg/Type"):
        BagWriter(tmp_path / "a", topics=[TopicInfo("/x", "JointState")])
    with pytest.raises(BagError, match="is the package of nope_msgs/msg/Thing installed"):
        BagWriter(tmp_path / "a", topics=[TopicInfo("/x", "nope_msgs/msg/Thing")])
    with pytest.raises(BagError, match="absolute"):
        BagWriter(tmp_path / "a", topics=[TopicInfo("x", "std_msgs/msg/String")])
    with pytest.raises(BagError, match="unknown QoS key"):
        BagWriter(tmp_path / "a", topics=[TopicInfo("/x", "std_msgs/msg/String", {"speed": 1})])
    writer = BagWriter(tmp_path / "b", topics=TOPICS)
    with pytest.raises(BagError, match="outside a trial"):
        writer.write("/clock", b"\x00\x01\x00\x00" + bytes(8), 1)
    writer.start_trial(0)
    with pytest.raises(BagError, match="still in progress"):
        writer.start_trial(1)
    with pytest.raises(BagError, match="'/nope' was not declared"):
        writer.write("/nope", b"", 1)
    with pytest.raises(BagError, match="reserved"):
        writer.end_trial("ok", message_count=3)
    writer.close()  # ends the open trial as aborted
    assert open_bag(tmp_path / "b").trials[0].status == "aborted"
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "b", topics=TOPICS)
    with pytest.raises(BagError, match="closed"):
        writer.start_trial(2)


def test_an_exception_in_a_trial_ends_it_as_aborted(tmp_path):
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / "c", topics=TOPICS) as writer:
            writer.start_trial("t0")
            raise RuntimeError("plant diverged")
    (trial,) = open_bag(tmp_path / "c").trials
    assert (trial.trial_id, trial.status, trial.info["reason"]) == (
        "t0",
        "aborted",
        "RuntimeError: plant diverged",
    )


def test_repair_refuses_a_bag_that_is_being_recorded(tmp_path):
    writer = BagWriter(tmp_path / "live", topics=TOPICS)
    writer.start_trial(0)
    with pytest.raises(BagError, match="is being recorded"):
        repair_bag(tmp_path / "live")
    writer.close()
    assert not repair_bag(tmp_path / "live").changed
