"""The sample bags in bags/: readable by independent readers, and they re-identify as stored."""

import json
from pathlib import Path

import numpy as np
import pytest

from sma_msgs_py import topics
from sma_msgs_py.convert import read_matrices, read_trial
from sma_msgs_py.labels import identified_trial
from sma_nodes.bag import open_bag
from sma_nodes.identifier.offline import find_bags, identify_bags

BAGS = Path(__file__).resolve().parents[2] / "bags"
SHIPPED = find_bags([BAGS])


def test_the_three_populations_are_shipped():
    assert sorted(p.name for p in SHIPPED) == [
        "samples__design",
        "samples__full_state_damaged",
        "samples__full_state_healthy",
    ]


@pytest.mark.parametrize("bag", SHIPPED, ids=lambda p: p.name)
def test_rosbags_and_mcap_ros2_agree_on_every_shipped_bag(bag):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ours = open_bag(bag)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert {c.topic: c.msgtype for c in reader.connections} == {
            name: t.type for name, t in ours.topics.items()
        }
        sensors = [c for c in reader.connections if c.topic == topics.SENSORS]
        positions = [
            reader.deserialize(raw, c.msgtype).position.tolist()
            for c, _, raw in reader.messages(sensors)
        ]
    assert counts == {name: t.message_count for name, t in ours.topics.items()}
    assert counts[topics.SENSORS] == 3 * 2000
    independent = []
    for summary in ours.files:
        independent += [
            list(m.ros_msg.position)
            for m in read_ros2_messages(str(summary.path), topics=[topics.SENSORS])
        ]
    assert positions == independent


@pytest.fixture(scope="module")
def reidentified():
    return identify_bags([BAGS])


def test_shipped_bags_re_identify_to_the_stored_result(reidentified):
    expected = json.loads((BAGS / "expected_results.json").read_text())
    document = reidentified
    for population in ("healthy", "damaged"):
        got, want = (
            document["cases"]["full_state"][population],
            expected["cases"]["full_state"][population],
        )
        np.testing.assert_allclose(got["K_diag"], want["K_diag"], rtol=1e-9)
        np.testing.assert_allclose(got["K_diag_true"], want["K_diag_true"], rtol=1e-9)
        assert got["fallbacks"] == want["fallbacks"]
    np.testing.assert_allclose(
        document["cases"]["full_state"]["T"], expected["cases"]["full_state"]["T"], rtol=1e-7
    )
    np.testing.assert_allclose(document["design"]["K"], expected["design"]["K"], rtol=1e-9)


def _live_outputs(bag_path):
    """What the live identifier published while recording: ``({index: {M, D, K}}, [designed gains])``."""
    bag = open_bag(bag_path)
    index_of, identified, designed = {}, {}, []
    for message in bag.messages(topics=[topics.TRIAL, topics.IDENTIFIED, topics.DESIGNED_GAIN]):
        msg = bag.decode(message)
        if message.topic == topics.TRIAL:
            info = read_trial(msg)
            index_of[info.trial] = info.index
            continue
        label, matrices = read_matrices(msg)
        if message.topic == topics.DESIGNED_GAIN:
            designed.append((label, matrices["F"]))
        else:
            identified[identified_trial(label)[0]] = matrices
    return {index_of[trial]: m for trial, m in identified.items()}, designed


def test_offline_re_identification_gives_the_live_design_model_and_gains_bit_for_bit(reidentified):
    """The bags hold what the live campaign published: every trial's identified M, D, K and the
    designed gain. Offline, the same trials give the same matrices, the same averaged design model
    and the same gain, to the last bit."""
    live = {path.name: _live_outputs(path) for path in SHIPPED}
    design_live, _ = live["samples__design"]
    design = reidentified["design"]
    offline_trials = {t["trial"]: t for t in design["population"]["trials"]}
    assert sorted(offline_trials) == sorted(design_live) == [0, 1, 2]
    for index, matrices in design_live.items():
        for name in ("M", "D", "K"):
            assert np.array_equal(np.array(offline_trials[index][name]), matrices[name])
    for name in ("M", "D", "K"):
        live_mean = np.mean([design_live[i][name] for i in sorted(design_live)], axis=0)
        assert np.array_equal(np.array(design[name]), live_mean)
    for population in ("healthy", "damaged"):
        identified, designed = live[f"samples__full_state_{population}"]
        offline = {t["trial"]: t for t in reidentified["cases"]["full_state"][population]["trials"]}
        assert sorted(offline) == sorted(identified) == [0, 1, 2]
        for index, matrices in identified.items():
            assert all(
                np.array_equal(np.array(offline[index][n]), matrices[n]) for n in ("M", "D", "K")
            )
        assert len(designed) == 3
        for label, gain in designed:
            assert label == "gain/full_state"
            assert np.array_equal(np.array(design["gains"]["full_state"]), gain)
