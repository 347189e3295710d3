"""The playback plan of ``bag_replay`` (no DDS): remaps, selection, time window, timing, windows."""

import math
from pathlib import Path

import pytest

from sma_nodes.bag import BagError, open_bag
from sma_nodes.bag.playback import (
    MAX_WINDOW,
    AckWindow,
    Timeline,
    ack_window,
    parse_remaps,
    plan_playback,
    replay_profile,
)

BAG = Path(__file__).resolve().parents[2] / "bags" / "samples__design"


@pytest.fixture(scope="module")
def bag():
    return open_bag(BAG)


def test_remaps_parse_and_malformed_ones_are_refused():
    assert parse_remaps(["/a:=/b", "", "/c:=/d/e"]) == {"/a": "/b", "/c": "/d/e"}
    for bad in ["/a", "/a:=", ":=/b", "a:=/b", "/a:=/b c", "/a:=/b:=/c"]:
        with pytest.raises(BagError, match="is not from:=to"):
            parse_remaps([bad])
    with pytest.raises(BagError, match="remapped twice"):
        parse_remaps(["/a:=/b", "/a:=/c"])


def test_the_whole_bag_is_every_topic_and_message(bag):
    plan = plan_playback(bag)
    assert plan.total == bag.message_count == sum(1 for _ in bag.messages())
    assert set(plan.topics) == set(bag.topics) and plan.names["/rig/sensors"] == "/rig/sensors"
    assert plan.origin_ns == bag.starting_time_ns and plan.end_ns is None


def test_selection_exclusion_remap_and_clock(bag):
    plan = plan_playback(
        bag,
        topics=["/rig/sensors", "/clock", "/rig/trial"],
        exclude_topics=["/rig/trial"],
        remap=["/rig/sensors:=/replay/sensors"],
    )
    assert plan.topics == ("/rig/sensors", "/clock")
    assert plan.names["/rig/sensors"] == "/replay/sensors"
    assert plan.total == 12000
    assert "/clock" not in plan_playback(bag, clock_hz=10.0).topics


def test_one_trial_and_a_time_window_count_what_they_hold(bag):
    trial = plan_playback(bag, trial=1)
    assert trial.trial_ids == (bag.trials[1].trial_id,)
    assert trial.total == bag.files[1].message_count
    window = plan_playback(
        bag, topics=["/rig/sensors"], trial=1, start_offset=1.0, playback_duration=2.0
    )
    times = [m.log_time_ns for m in bag.messages(topics=["/rig/sensors"], trials=trial.trial_ids)]
    start = bag.files[1].starting_time_ns + 1_000_000_000
    assert window.origin_ns == start and window.end_ns == start + 2_000_000_000
    assert window.total == sum(start <= t <= start + 2_000_000_000 for t in times) > 0


@pytest.mark.parametrize(
    "options, message",
    [
        ({"topics": ["/nope"]}, "no topic /nope"),
        ({"exclude_topics": ["/nope"]}, "no topic /nope"),
        ({"remap": ["/nope:=/x"]}, "no topic /nope"),
        ({"remap": ["/rig/sensors"]}, "is not from:=to"),
        ({"trial": 3}, "trial 3 is out of range"),
        ({"trial": -2}, "trial -2 is out of range"),
        ({"start_offset": -1.0}, "start_offset must be"),
        ({"playback_duration": -1.0}, "playback_duration must be"),
        ({"start_offset": 1e3}, "past the end"),
        ({"clock_hz": math.nan}, "clock must be"),
    ],
)
def test_bad_input_is_refused_in_one_line(bag, options, message):
    with pytest.raises(BagError, match=message) as caught:
        plan_playback(bag, **options)
    assert "\n" not in str(caught.value)


def test_timeline_follows_rate_changes_pauses_and_steps():
    line = Timeline(rate=2.0)
    line.start(10_000_000_000, now=100.0)
    assert line.due(12_000_000_000) == pytest.approx(101.0)  # 2 s of bag time at twice the speed
    line.set_rate(1.0, now=100.5)  # bag time 11 s reached
    assert line.bag_time_ns(100.5) == 11_000_000_000
    assert line.due(12_000_000_000) == pytest.approx(101.5)
    line.set_paused(True, now=101.0)
    assert line.due(12_000_000_000) == math.inf and line.bag_time_ns(200.0) == 11_500_000_000
    line.played(12_000_000_000, now=201.0)  # play_next
    line.set_paused(False, now=202.0)
    assert line.due(13_000_000_000) == pytest.approx(203.0)
    line.set_rate(0.0, now=202.0)
    assert line.due(99_000_000_000) == -math.inf


def test_the_window_is_what_the_writer_can_resend():
    stream = {
        "history": "keep_last",
        "depth": 5000,
        "reliability": "reliable",
        "durability": "volatile",
    }
    latched = {**stream, "depth": 1, "durability": "transient_local"}
    assert replay_profile(stream, 6000, pacing=True)["depth"] == 6000
    assert replay_profile(stream, 10**7, pacing=True)["depth"] == MAX_WINDOW
    assert replay_profile(stream, 6000, pacing=False) == stream
    # late joiners get what was recorded
    assert replay_profile(latched, 6000, pacing=True) == latched
    assert ack_window(latched) == 1 and ack_window({**stream, "reliability": "best_effort"}) is None
    assert ack_window({"history": "keep_all", "reliability": "reliable"}) == MAX_WINDOW


def test_ack_window_counts_waits_and_warns_once():
    window = AckWindow({"/a": 2, "/b": None})
    for _ in range(2):
        assert not window.full("/a")
        window.published("/a")
        window.published("/b")
    assert window.full("/a") and not window.full("/b") and window.waiting() == ["/a"]
    assert "/a: up to 2 message(s)" in window.stalled("/a", 10.0)
    assert window.give_up("/a", 500) is None  # already warned for /a
    assert window.unacknowledged == {"/a": 2, "/b": 0} and window.waiting() == []
    window.published("/a")
    window.acked("/a")
    assert window.waiting() == [] and window.total_unacknowledged == 2
