"""Crash safety: a recorder killed with SIGKILL mid-trial loses that trial only, and repair recovers it.

The recorder is a separate Python process. It prints a line after each
finished trial and, in trial 3, after it has written (and flushed) some
messages and then written more that stay in memory; it then blocks on its
stdin, so the kill happens at a known point without any sleep.
"""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sma_nodes.bag import TruncatedBagError, open_bag, repair_bag
from sma_nodes.bag.mcapio import check_file
from sma_nodes.bag.metadata import read_metadata

from . import joint_state, log_time, messages_per_trial, position

REPO_ROOT = Path(__file__).resolve().parents[2]
SAMPLES = 30
FLUSHED = 5  # samples of trial 3 flushed to the file before the kill
UNFLUSHED = 7  # samples of trial 3 still in the writer's memory at the kill

CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from tests.bag import CUSTOM, TOPICS, write_sample
    from sma_nodes.bag import BagWriter

    directory, mode, samples, flushed, unflushed = sys.argv[2], sys.argv[3], *map(int, sys.argv[4:7])
    writer = BagWriter(directory, "trials", TOPICS, CUSTOM, flush_interval_s=None)
    for trial in range(3):
        writer.start_trial(trial, case="open_loop")
        for k in range(samples):
            write_sample(writer, trial, k)
        writer.end_trial("ok")
        print(f"trial {trial} done", flush=True)
    writer.start_trial(3, case="open_loop")
    if mode == "partial":
        for k in range(flushed):
            write_sample(writer, 3, k)
        writer.flush()
        for k in range(flushed, flushed + unflushed):
            write_sample(writer, 3, k)
    print("trial 3 in progress", flush=True)
    sys.stdin.readline()  # wait here to be killed
""")


def record_and_kill(tmp_path: Path, mode: str) -> Path:
    script = tmp_path / "recorder.py"
    script.write_text(CHILD)
    directory = tmp_path / "trials"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(script),
            str(REPO_ROOT),
            str(directory),
            mode,
            str(SAMPLES),
            str(FLUSHED),
            str(UNFLUSHED),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        for expected in ["trial 0 done", "trial 1 done", "trial 2 done", "trial 3 in progress"]:
            line = proc.stdout.readline().strip()
            if line != expected:
                proc.kill()
                _, err = proc.communicate(timeout=60)
                pytest.fail(f"recorder printed {line!r}, expected {expected!r}; stderr:\n{err}")
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=60) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=60)
        proc.stdout.close()
        proc.stderr.close()
        proc.stdin.close()
    return directory


def rosbags_counts(directory: Path) -> dict:
    with AnyReader([directory], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts: dict = {}
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        return counts


def test_sigkill_mid_trial_loses_only_that_trial_and_repair_recovers_it(tmp_path):
    directory = record_and_kill(tmp_path, "partial")
    assert sorted(p.name for p in directory.glob("*.mcap")) == [
        f"trials_{i}.mcap" for i in range(4)
    ]
    assert [f.path for f in read_metadata(directory).files] == [
        f"trials_{i}.mcap" for i in range(3)
    ]

    # Trials 0-2 are whole, for mcap ...
    for trial in range(3):
        with open(directory / f"trials_{trial}.mcap", "rb") as stream:
            reader = make_reader(stream)
            assert reader.get_summary().statistics.message_count == messages_per_trial(SAMPLES)
            times = [m.log_time for _, c, m in reader.iter_messages(topics=["/rig/sensors"])]
            assert times == [log_time(trial, k) for k in range(SAMPLES)]
    # ... and for open_bag, which points at the cut file without refusing the bag.
    with pytest.raises(TruncatedBagError, match="trials_3.mcap"):
        check_file(directory / "trials_3.mcap")
    bag = open_bag(directory)
    assert [(t.trial_id, t.status) for t in bag.trials] == [("0", "ok"), ("1", "ok"), ("2", "ok")]
    assert [p.name for p in bag.unlisted_files] == ["trials_3.mcap"]
    assert sum(1 for _ in bag.messages()) == 3 * messages_per_trial(SAMPLES)
    assert rosbags_counts(directory)["/rig/sensors"] == 3 * SAMPLES

    report = repair_bag(directory)
    assert [(f.file, f.action) for f in report.files] == [
        ("trials_0.mcap", "kept"),
        ("trials_1.mcap", "kept"),
        ("trials_2.mcap", "kept"),
        ("trials_3.mcap", "rewritten"),
    ]
    cut = report.files[3]
    assert (cut.trial_id, cut.status, cut.message_count) == (
        "3",
        "aborted",
        messages_per_trial(FLUSHED),
    )
    assert report.metadata_rewritten and report.changed
    assert "trials_3.mcap: rewritten (trial 3, aborted)" in str(report)

    # The whole bag now reads with rosbags, the flushed part of trial 3 included.
    assert rosbags_counts(directory) == {
        "/rig/sensors": 3 * SAMPLES + FLUSHED,
        "/clock": 3 * SAMPLES + FLUSHED,
        "/rig/command": 3 * SAMPLES + FLUSHED,
        "/diagnostics": 4,
    }
    bag = open_bag(directory)
    assert bag.unlisted_files == []
    assert [(t.trial_id, t.status, t.repaired) for t in bag.trials] == [
        ("0", "ok", False),
        ("1", "ok", False),
        ("2", "ok", False),
        ("3", "aborted", True),
    ]
    assert bag.trials[3].info == {"case": "open_loop"}
    trial3 = [bag.decode(m) for m in bag.messages(topics="/rig/sensors", trials=[3])]
    assert [list(m.position) for m in trial3] == [
        [position(3, k, j) for j in range(3)] for k in range(FLUSHED)
    ]

    again = repair_bag(directory)
    assert not again.changed
    assert "nothing to repair" in str(again)


def test_sigkill_before_the_first_chunk_drops_the_empty_trial(tmp_path):
    directory = record_and_kill(tmp_path, "started")
    report = repair_bag(directory)
    assert [(f.file, f.action) for f in report.files][-1] == ("trials_3.mcap", "dropped")
    assert report.dropped_trials == ["3"]
    assert not (directory / "trials_3.mcap").exists()
    bag = open_bag(directory)
    assert [t.trial_id for t in bag.trials] == ["0", "1", "2"]
    assert bag.custom_data["rig_dropped_trials"] == "3"
    assert rosbags_counts(directory)["/diagnostics"] == 3


def test_messages_reach_the_file_every_flush_interval(tmp_path, monkeypatch):
    import sma_nodes.bag.writer as writer_module
    from sma_nodes.bag import BagWriter
    from sma_nodes.bag.mcapio import scan_file

    from . import CUSTOM, TOPICS, write_sample

    class FakeClock:  # wall time under the test's control
        now = 0

        @classmethod
        def monotonic_ns(cls):
            return cls.now

        time_ns = staticmethod(writer_module.time.time_ns)

    monkeypatch.setattr(writer_module, "time", FakeClock)
    writer = BagWriter(tmp_path / "b", "b", TOPICS, CUSTOM, flush_interval_s=1.0)
    writer.start_trial(0)
    path = tmp_path / "b" / "b_0.mcap"
    for k in range(4):
        write_sample(writer, 0, k)
    assert scan_file(path).messages == []  # still in the writer's chunk
    FakeClock.now = 1_000_000_000  # a second later, the next write flushes ...
    write_sample(writer, 0, 4)  # ... the first of its 3 messages, that is
    assert len(scan_file(path).messages) == messages_per_trial(4) + 1
    write_sample(writer, 0, 5)
    assert len(scan_file(path).messages) == messages_per_trial(4) + 1
    FakeClock.now = 2_000_000_000
    write_sample(writer, 0, 6)
    assert len(scan_file(path).messages) == messages_per_trial(6) + 1
    writer.close()


def test_a_resumed_recording_appends_after_the_repaired_trial(tmp_path):
    """After a kill mid-trial, a writer in append mode mends the cut file and numbers on."""
    from sma_nodes.bag import BagWriter, TopicInfo, open_bag

    topics_ = [TopicInfo("/rig/sensors", "sensor_msgs/msg/JointState")]
    bag = tmp_path / "resumed"
    first = BagWriter(bag, topics=topics_, custom_data={"population": "p"})
    for trial in ("a", "b"):
        first.start_trial(trial)
        first.write("/rig/sensors", serialize_message(joint_state(0, 0)), 1_000 + len(trial))
        first.end_trial("ok")
    first.start_trial("c")
    first.write("/rig/sensors", serialize_message(joint_state(0, 0)), 5_000)
    first.flush()
    first._lock.release()  # what the kernel does at SIGKILL; the file stays cut
    (bag / "resumed_3.mcap").write_bytes(b"")  # a file killed before its header reached the disk
    second = BagWriter(bag, topics=topics_, custom_data={"population": "p"}, append=True)
    second.start_trial("c-again")
    second.write("/rig/sensors", serialize_message(joint_state(0, 0)), 9_000)
    second.end_trial("ok")
    second.close()
    reopened = open_bag(bag)
    assert [(t.trial_id, t.status) for t in reopened.trials] == [
        ("a", "ok"),
        ("b", "ok"),
        ("c", "aborted"),
        ("c-again", "ok"),
    ]
    assert reopened.topics["/rig/sensors"].message_count == 4
    assert reopened.trials[-1].file == "resumed_4.mcap"  # the unrepairable leftover is stepped over
    with pytest.raises(Exception, match="population"):
        BagWriter(bag, topics=topics_, custom_data={"population": "other"}, append=True)
