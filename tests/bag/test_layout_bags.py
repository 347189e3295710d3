"""A trial of a layout with accelerometers, recorded as the identifier records it: its bag holds
``/rig/accelerations`` (rosbags and ``mcap_ros2`` read the accelerations back, value by value), and
re-identified from the bag it gives the offline result (issue 27 item 5)."""

import dataclasses
import logging

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sma_msgs_py import topics
from sma_msgs_py.convert import (
    SampleCodec,
    SampleKey,
    TrialInfo,
    acceleration_channels,
    acceleration_message,
    joint_channels,
    trial_message,
)
from sma_nodes.bag import open_bag
from sma_nodes.bag.cdr import length_function
from sma_nodes.bag.schema import full_text
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.experiment.config import config_from_dict
from sma_nodes.core.experiment.results import evaluate_trial
from sma_nodes.core.experiment.trial_setup import make_controller, make_plant, noise_levels
from sma_nodes.identifier.offline import identify_bag, identify_bags
from sma_nodes.identifier.recorder import TrialRecorder, bag_name
from sma_nodes.nodes.bag_replay import BagReplay
from sma_nodes.nodes.identifier_node import Identifier

from ..graph.harness import InProcessGraph, wait_until
from . import read_with_mcap_ros2

SAMPLES = 1500
CONFIG = config_from_dict(
    {
        "structure": {"scatter": "fixed"},
        "trial": {"samples": SAMPLES, "seed": 9},
        "sensors": {"channels": [[1, "displacement"], [2, "acceleration"], [3, "acceleration"]]},
        "actuators": {"dofs": [3]},
        "control": {"cases": ["open_loop"]},
    }
)
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"


def _exact(msg, type_name):
    """The message's bytes as DDS delivers them (rmw_fastrtps pads serialize_message's buffer)."""
    data = serialize_message(msg)
    return data[: length_function(type_name, full_text(type_name))(data)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """``(bag directory, simulated record, truth)`` of one trial of :data:`CONFIG`'s layout."""
    tmp_path = tmp_path_factory.mktemp("layout_bag")
    layout = CONFIG.layout
    truth, plant = make_plant(CONFIG, "healthy", 0, *noise_levels(CONFIG, "open_loop", None))
    controller = make_controller(CONFIG, "open_loop", None, "healthy", 0)
    record = simulate_trial(plant, controller, SAMPLES, "stepper")[0]
    info = TrialInfo(
        "rig", 41, "healthy", 0, 9, SAMPLES, 5.0, "open_loop/healthy", "running", 3, 0, "",
        sensors="1:displacement,2:acceleration,3:acceleration",
        actuators="3",
    )  # fmt: skip
    joint, accel = (
        list(joint_channels(layout.channels)),
        list(acceleration_channels(layout.channels)),
    )
    sensor_codec = SampleCodec(3, "sensor", layout.channels)
    force_codec = SampleCodec(3, "force", layout.actuators)
    period = round(1e9 / 5.0)

    recorder = TrialRecorder(tmp_path, "unit", "rig", logging.getLogger("recorder"))
    recorder.record(topics.TRIAL, trial_message(info, 0), 0)
    for k in range(SAMPLES):
        key, stamp = SampleKey("rig", 41, k), k * period
        y = record.measured[k]
        messages = (
            (
                topics.ACCELERATIONS,
                _exact(acceleration_message(key, stamp, y[accel], 3, layout.channels), TRAJECTORY),
            ),
            (topics.SENSORS, sensor_codec.encode(key, stamp, y[joint])),
            (topics.ACTUATOR, force_codec.encode(key, stamp, record.command[k])),
            (topics.EXCITATION, force_codec.encode(key, stamp, record.excitation[k])),
        )
        for topic, data in messages:
            recorder.record(topic, data, stamp + 1, (41, k))
    recorder.record(topics.TRIAL, trial_message(dataclasses.replace(info, state="complete"), 0), 0)
    recorder.finish_trial(41)
    recorder.close()
    return tmp_path / bag_name("unit", info.label), record, truth


def _offline(record, truth):
    return evaluate_trial(
        CONFIG,
        0,
        record.excitation,
        record.measured[:, list(CONFIG.layout.identified_channels)],
        truth,
        "open_loop",
        None,
    )


def test_a_layout_s_bag_holds_its_accelerations_and_re_identifies_as_offline(recorded):
    directory, record, truth = recorded
    layout = CONFIG.layout
    accel = list(acceleration_channels(layout.channels))
    bag = open_bag(directory)
    assert [(t.trial_id, t.status) for t in bag.trials] == [("41", "ok")]
    assert bag.topics[topics.ACCELERATIONS].type == TRAJECTORY
    # rosbags reads the accelerations back, value by value
    read = []
    with AnyReader([directory], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if c.topic == topics.ACCELERATIONS]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            read.append(np.asarray(msg.points[0].accelerations))
    read = np.array(read)
    np.testing.assert_array_equal(read[:, [1, 2]], record.measured[:, accel])
    assert np.isnan(read[:, 0]).all()
    # and so does mcap_ros2
    (mcap,) = directory.glob("*.mcap")
    decoded = read_with_mcap_ros2(mcap, topics=[topics.ACCELERATIONS])
    assert len(decoded) == SAMPLES
    np.testing.assert_array_equal(
        [list(ros.points[0].accelerations)[1:] for _, _, ros in decoded],
        record.measured[:, accel],
    )

    # re-identified from the bag, with the layout its announcement declares: the offline result
    label, results = identify_bag(directory, CONFIG.replace(sensors={"channels": None}))
    ((stored_info, result),) = results
    assert stored_info.channels == layout.channels
    offline = _offline(record, truth)
    assert result.quality == offline.quality != "failed"
    for name in ("M", "D", "K"):
        np.testing.assert_array_equal(getattr(result, name), getattr(offline, name))


def test_sma_rig_identify_s_document_says_the_layout_the_bag_announced(recorded):
    """``identify_bags`` with today's config: its document names the bag's layout, not the config's."""
    directory, _, _ = recorded
    today = CONFIG.replace(sensors={"channels": None}, actuators={"dofs": None})
    document = identify_bags([directory], today)
    channels = [list(c) for c in CONFIG.layout.channels]
    assert document["config"]["sensors"]["channels"] == channels
    assert document["config"]["actuators"]["dofs"] == [3]
    assert document["layout"]["channels"] == channels
    assert document["layout"]["actuators"] == [3]
    assert document["layout"]["statement"] == CONFIG.identifiability.statement()


@pytest.mark.slow  # a node graph
def test_bag_replay_carries_the_accelerations_to_an_identifier_that_re_identifies_exactly(recorded):
    directory, record, truth = recorded
    inputs = [topics.TRIAL, topics.SENSORS, topics.ACCELERATIONS, topics.EXCITATION]
    graph = InProcessGraph()
    layout = {"sensors.channels": "1:displacement,2:acceleration,3:acceleration"}
    identifier = graph.add(Identifier, {"gap_grace_s": 60.0, **layout, "actuators.dofs": [3]})
    replay = graph.add(
        BagReplay,
        {"bag": str(directory), "rate": 0.0, "wait_for_subscribers": 1, "topics": inputs},
    )
    graph.start()
    try:
        wait_until(
            lambda: len(identifier.populations.get("open_loop/healthy", [])) == 1,
            300,
            "the replayed trial identified",
        )
    finally:
        graph.close()
    assert replay.published == sum(open_bag(directory).topics[t].message_count for t in inputs)
    ((info, result),) = identifier.populations["open_loop/healthy"]
    assert info.actuators == "3"
    offline = _offline(record, None)  # the bag holds no truth
    for name in ("M", "D", "K"):
        np.testing.assert_array_equal(getattr(result, name), getattr(offline, name))
