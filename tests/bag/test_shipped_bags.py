"""The sample bags in bags/: readable by independent readers, and they re-identify as stored."""

import json
from pathlib import Path

import numpy as np
import pytest

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.offline import find_bags, identify_bags

BAGS = Path(__file__).resolve().parents[2] / "bags"
SHIPPED = find_bags([BAGS])


def test_the_three_populations_are_shipped():
    assert sorted(p.name for p in SHIPPED) == ["samples__design", "samples__full_state_damaged", "samples__full_state_healthy"]


@pytest.mark.parametrize("bag", SHIPPED, ids=lambda p: p.name)
def test_rosbags_and_mcap_ros2_agree_on_every_shipped_bag(bag):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ours = open_bag(bag)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert {c.topic: c.msgtype for c in reader.connections} == {name: t.type for name, t in ours.topics.items()}
        sensors = [c for c in reader.connections if c.topic == topics.SENSORS]
        positions = [reader.deserialize(raw, c.msgtype).position.tolist() for c, _, raw in reader.messages(sensors)]
    assert counts == {name: t.message_count for name, t in ours.topics.items()}
    assert counts[topics.SENSORS] == 3 * 2000
    independent = []
    for summary in ours.files:
        independent += [list(m.ros_msg.position) for m in read_ros2_messages(str(summary.path), topics=[topics.SENSORS])]
    assert positions == independent


def test_shipped_bags_re_identify_to_the_stored_result():
    expected = json.loads((BAGS / "expected_results.json").read_text())
    document = identify_bags([BAGS])
    for population in ("healthy", "damaged"):
        got, want = document["cases"]["full_state"][population], expected["cases"]["full_state"][population]
        np.testing.assert_allclose(got["K_diag"], want["K_diag"], rtol=1e-9)
        np.testing.assert_allclose(got["K_diag_true"], want["K_diag_true"], rtol=1e-9)
        assert got["fallbacks"] == want["fallbacks"]
    np.testing.assert_allclose(document["cases"]["full_state"]["T"], expected["cases"]["full_state"]["T"], rtol=1e-7)
    np.testing.assert_allclose(document["design"]["K"], expected["design"]["K"], rtol=1e-9)
