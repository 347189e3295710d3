"""The identifier's TrialRecorder fed directly (no DDS): which file each message lands in, and each file's status."""

import dataclasses
import logging

import numpy as np
from rclpy.serialization import serialize_message

from sma_msgs_py import topics
from sma_msgs_py.convert import SampleKey, TrialInfo, force_message, sensor_message, trial_message
from sma_nodes.bag import open_bag
from sma_nodes.identifier.recorder import TrialRecorder, bag_name

SAMPLES = 20
PERIOD = 200_000_000


def _announce(recorder, info, state):
    recorder.record(topics.TRIAL, trial_message(dataclasses.replace(info, state=state), 0), 0)


def _sample(recorder, trial, index, topics_=topics.SAMPLE_TOPICS, rig="rig"):
    key = SampleKey(rig, trial, index)
    for topic in topics_:
        msg = (
            sensor_message(key, index * PERIOD, np.zeros(6))
            if topic == topics.SENSORS
            else force_message(key, index * PERIOD, np.zeros(3))
        )
        # as a raw subscription takes it: exact bytes (serialize_message pads JointState by 4)
        data = serialize_message(msg)[:-4]
        recorder.record(topic, data, index + 1, (trial, index))


def _info(trial, rig="rig"):
    return TrialInfo(
        rig=rig,
        trial=trial,
        population="healthy",
        index=0,
        seed=1,
        samples=SAMPLES,
        rate_hz=5.0,
        label="open_loop/healthy",
        state="running",
        dofs=3,
        start_ns=0,
    )


def test_samples_before_their_announcement_are_kept_and_a_whole_trial_is_ok(tmp_path):
    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    info = _info(7)
    _sample(recorder, 7, 0)  # overtook the start announcement
    _announce(recorder, info, "running")
    for index in range(1, SAMPLES):
        _sample(recorder, 7, index)
    _announce(recorder, info, "complete")
    recorder.finish_trial(7)
    recorder.close()
    bag = open_bag(tmp_path / bag_name("unit", info.label))
    assert [(t.trial_id, t.status) for t in bag.trials] == [("7", "ok")]
    assert sum(1 for _ in bag.messages(topics=[topics.SENSORS])) == SAMPLES
    assert recorder.late == 0


def _complete_trial_but(recorder, info, lagging):
    """Trial ``info`` run to completion, its samples ``lagging`` ((topic, index) pairs) not yet in."""
    _announce(recorder, info, "running")
    for index in range(SAMPLES):
        _sample(
            recorder,
            info.trial,
            index,
            tuple(t for t in topics.SAMPLE_TOPICS if (t, index) not in lagging),
        )
    _announce(recorder, info, "complete")


def _messages_per_file(directory):
    """``{file name: {topic: count}}`` read by foxglove's mcap reader, not the rig's own."""
    from mcap.reader import make_reader

    counts = {}
    for path in sorted(directory.glob("*.mcap")):
        with open(path, "rb") as stream:
            per_topic = counts.setdefault(path.name, {})
            for _, channel, _ in make_reader(stream).iter_messages():
                per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    return counts


def test_a_complete_trial_stays_open_for_its_late_samples_after_the_next_trial_begins(tmp_path):
    """One stream lags (the identifier's command callback behind): the next trial waits for the first to close."""
    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    first, second = _info(7), _info(8)
    lagging = {(topics.EXCITATION, 5)} | {(topics.ACTUATOR, i) for i in range(SAMPLES - 3, SAMPLES)}
    _complete_trial_but(recorder, first, lagging)
    _announce(recorder, second, "running")  # the next trial starts before the first's file is whole
    for index in range(4):
        _sample(recorder, 8, index)
    for topic, index in sorted(lagging):
        _sample(recorder, 7, index, (topic,))
    for index in range(4, SAMPLES):
        _sample(recorder, 8, index)
    _announce(recorder, second, "complete")
    recorder.finish_trial(8)
    recorder.close()
    directory = tmp_path / bag_name("unit", first.label)
    trials = open_bag(directory).trials
    assert [(t.trial_id, t.status) for t in trials] == [("7", "ok"), ("8", "ok")]
    assert recorder.late == 0
    files = _messages_per_file(directory)
    assert [files[trial.file] for trial in trials] == [
        {topics.TRIAL: 2, **dict.fromkeys(topics.SAMPLE_TOPICS, SAMPLES)},
        {topics.TRIAL: 2, **dict.fromkeys(topics.SAMPLE_TOPICS, SAMPLES)},
    ]


def test_a_trial_identified_while_the_one_before_waits_is_closed_when_that_one_closes(tmp_path):
    """The next trial completes and is identified while the first still waits for its commands:
    both files close as soon as the commands are in, without waiting for shutdown."""
    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    first, second = _info(7), _info(8)
    lagging = {(topics.ACTUATOR, i) for i in range(SAMPLES - 3, SAMPLES)}
    _complete_trial_but(recorder, first, lagging)
    _announce(recorder, second, "running")
    for index in range(SAMPLES):
        _sample(recorder, 8, index)
    _announce(recorder, second, "complete")
    recorder.finish_trial(7)
    recorder.finish_trial(8)  # its result is in before the first trial's last commands
    for topic, index in sorted(lagging):
        _sample(recorder, 7, index, (topic,))
    directory = tmp_path / bag_name("unit", first.label)
    trials = open_bag(directory).trials
    assert [(t.trial_id, t.status) for t in trials] == [("7", "ok"), ("8", "ok")]
    recorder.close()
    assert recorder.late == 0


def test_a_trial_whose_late_samples_never_come_is_closed_after_the_grace_and_says_how_many(
    tmp_path,
):
    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    first, second = _info(7), _info(8)
    _complete_trial_but(recorder, first, {(topics.EXCITATION, 5)})
    _announce(recorder, second, "running")
    _sample(recorder, 8, 0)
    recorder.expire(60.0)  # its grace has not passed: still waiting
    assert open_bag(tmp_path / bag_name("unit", first.label)).trials == []
    recorder.expire(0.0)
    _sample(recorder, 7, 5, (topics.EXCITATION,))  # too late for its closed file
    _sample(recorder, 8, 1)
    recorder.close()
    directory = tmp_path / bag_name("unit", first.label)
    trials = open_bag(directory).trials
    assert [(t.trial_id, t.status) for t in trials] == [("7", "invalid"), ("8", "aborted")]
    assert trials[0].info["reason"] == "closed with samples missing {'/rig/excitation': 1}"
    assert recorder.late == 1
    # the next trial's samples that waited in memory are in its own file, with the later ones
    assert _messages_per_file(directory)[trials[1].file][topics.SENSORS] == 2


def test_a_third_trial_ends_the_wait_and_the_trial_it_cut_off_keeps_its_samples(tmp_path):
    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    first, second, third = _info(7), _info(8), _info(9)
    _complete_trial_but(recorder, first, {(topics.ACTUATOR, 0)})
    _announce(recorder, second, "running")
    _sample(recorder, 8, 0)
    _announce(recorder, third, "running")  # a restarted plant: trial 8 never completes
    _sample(recorder, 9, 0)
    recorder.close()
    directory = tmp_path / bag_name("unit", first.label)
    trials = open_bag(directory).trials
    assert [(t.trial_id, t.status) for t in trials] == [
        ("7", "invalid"),
        ("8", "aborted"),
        ("9", "aborted"),
    ]
    files = _messages_per_file(directory)
    assert [files[t.file].get(topics.SENSORS, 0) for t in trials] == [SAMPLES, 1, 1]


def test_a_trial_whose_last_samples_are_on_their_way_at_shutdown_is_aborted(tmp_path):
    """The plant completed the trial, but the recorder stops before its last command is in."""
    recorder = TrialRecorder(tmp_path, "unit", "rig2", logging.getLogger("recorder"))
    info = _info(7, rig="rig2")
    _announce(recorder, info, "running")
    for index in range(SAMPLES):
        _sample(
            recorder,
            7,
            index,
            topics.SAMPLE_TOPICS if index < SAMPLES - 1 else (topics.SENSORS, topics.EXCITATION),
            rig="rig2",
        )
    _announce(recorder, info, "complete")
    recorder.close()
    (trial,) = open_bag(tmp_path / bag_name("unit", info.label)).trials
    assert trial.status == "aborted"
    assert trial.info["reason"] == (
        "recorder stopped with samples missing {'/rig2/actuator_command': 1}"
    )
    # the file holds the rig's own names
    assert open_bag(tmp_path / bag_name("unit", info.label)).topics.keys() >= {
        "/rig2/sensors",
        "/rig2/actuator_command",
    }
