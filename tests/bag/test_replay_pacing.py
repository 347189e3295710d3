"""``bag_replay`` paced on acknowledgements: a slow subscriber in another process misses nothing."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock

from sma_msgs_py import topics
from sma_nodes.nodes.bag_replay import BagReplay

from ..graph.harness import InProcessGraph, Probe, fresh_domain, wait_until
from .counting_subscriber import recorded_digests, replay_to_subscriber

BAG = Path(__file__).resolve().parents[2] / "bags" / "samples__design"


@pytest.mark.slow
@pytest.mark.parametrize("wait_for_all_acked_ms", [0, -1], ids=["pacing", "no_pacing"])
def test_a_slow_subscriber_gets_every_message_in_order_only_with_pacing(
    tmp_path, wait_for_all_acked_ms
):
    """Every topic of a shipped bag at rate 0 to a subscriber sleeping 1 ms per message."""
    expected = recorded_digests(BAG)
    parameters = {"rate": 0.0, "wait_for_all_acked_ms": wait_for_all_acked_ms}
    received, log = replay_to_subscriber(
        BAG, tmp_path, fresh_domain(), sleep_ms=1.0, parameters=parameters
    )
    counts = {t: len(d) for t, d in received["topics"].items()}
    recorded = {t: len(d) for t, d in expected.items()}
    print(f"wait_for_all_acked_ms={wait_for_all_acked_ms}: received {counts} of {recorded}")
    if wait_for_all_acked_ms >= 0:
        assert received["topics"] == expected, log
        assert sum(counts.values()) == 24015
    else:
        assert sum(counts.values()) < sum(recorded.values()), "no loss without pacing"
    assert "Traceback" not in log


@pytest.mark.parametrize(
    "parameter, message",
    [
        ("topics:=[/nope]", "no topic /nope"),
        ("start_offset:=-1.0", "start_offset must be"),
        ("playback_duration:=-2", "playback_duration must be"),
        ("start_offset:=1000.0", "past the end"),
        ("trial:=7", "trial 7 is out of range"),
        ("remap:=[/rig/sensors]", "is not from:=to"),
        ("rate:=fast", "rate must be a number"),
        ("wait_for_all_acked_ms:=-5", "wait_for_all_acked_ms must be"),
        ("trial:=first", "parameter trial"),
    ],
)
def test_bad_replay_input_exits_2_with_one_line(parameter, message):
    command = [
        sys.executable,
        "-m",
        "sma_nodes.nodes.bag_replay",
        "--ros-args",
        "-p",
        f"bag:={BAG}",
        "-p",
        parameter,
    ]
    env = {**os.environ, "ROS_DOMAIN_ID": str(fresh_domain())}
    run = subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)
    assert run.returncode == 2, run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr


@pytest.mark.slow
def test_pause_play_next_rate_and_resume_through_the_nodes_interfaces():
    graph = InProcessGraph()
    replay = graph.add(
        BagReplay, {"bag": str(BAG), "topics": [topics.TRIAL], "rate": 0.0, "start_paused": True}
    )
    probe = graph.add(Probe, subscriptions=[(DiagnosticArray, topics.TRIAL, topics.EVENT_QOS)])
    graph.start()
    try:
        writer = replay.publishers_[topics.TRIAL]
        wait_until(lambda: writer.get_subscription_count() == 1, 30, "the probe to match")
        step = probe.call("/bag_replay/play_next")
        assert step.success, step.message
        wait_until(lambda: len(probe.received[topics.TRIAL]) == 1, 30, "the stepped message")
        refused = probe.set_remote("/bag_replay", rate=-1.0)
        assert not refused.successful and "rate must be" in refused.reason
        assert probe.set_remote("/bag_replay", rate=100.0).successful
        assert probe.call("/bag_replay/toggle_paused").message == "playing"
        assert not probe.call("/bag_replay/play_next").success  # not paused
        wait_until(replay.done.is_set, 60, "the replay")
        wait_until(lambda: len(probe.received[topics.TRIAL]) == 6, 30, "every announcement")
    finally:
        graph.close()
    assert replay.timeline.rate == 100.0


@pytest.mark.slow
def test_clock_is_published_from_bag_time_instead_of_the_recorded_one():
    graph = InProcessGraph()
    replay = graph.add(
        BagReplay,
        {
            "bag": str(BAG),
            "topics": [topics.SENSORS, topics.CLOCK],
            "clock": 50.0,
            "rate": 4.0,
            "start_offset": 1.0,
            "playback_duration": 1.0,
            "start_paused": True,
        },
    )
    probe = graph.add(Probe, subscriptions=[(Clock, topics.CLOCK, topics.CLOCK_QOS)])
    graph.start()
    try:
        writer = replay.clock_publisher
        wait_until(lambda: writer.get_subscription_count() == 1, 30, "the probe to match")
        assert probe.call("/bag_replay/resume").success
        wait_until(replay.done.is_set, 60, "the replay")
    finally:
        graph.close()
    stamps = [m.clock.sec + m.clock.nanosec * 1e-9 for _, m in probe.received[topics.CLOCK]]
    start = (replay.plan.origin_ns) / 1e9
    assert topics.CLOCK not in replay.topics and len(stamps) >= 5  # 0.25 s of wall time at 50 Hz
    assert stamps == sorted(stamps), [round(s - start, 4) for s in stamps]
    assert start - 1e-6 <= stamps[0] and stamps[-1] <= start + 1.0 + 1e-6
