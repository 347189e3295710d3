"""``bag_replay -p wait_for_subscribers:=1`` holds a replay for a rig's readers, any rig's.

docs/bags.md replays rig1's bag (``/rig1/...`` topics) to an identifier started
in rig1's namespace. The reader here subscribes only after the replay process
is up; every sample reaches it only if the replay waited for it.
"""

import os

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from sensor_msgs.msg import JointState

from sma_msgs_py import topics
from sma_nodes.campaign.launcher import start_node
from tests.graph.harness import InProcessGraph, Probe, fresh_domain, wait_until

pytestmark = pytest.mark.slow

BAG = "bags/samples__design"
RIG = "rig1"
DATA = [
    (JointState, topics.SENSORS, topics.STREAM_QOS),
    (JointState, topics.EXCITATION, topics.STREAM_QOS),
    (DiagnosticArray, topics.TRIAL, topics.EVENT_QOS),
]


def _recorded_sensors(bag) -> int:
    count = 0
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as stream:
            count += sum(1 for _ in make_reader(stream).iter_messages(topics=[topics.SENSORS]))
    return count


def test_a_rig1_replay_waits_for_its_readers(repo_root, tmp_path):
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    log_path = tmp_path / "replay.log"
    expected = _recorded_sensors(repo_root / BAG)
    sensors = topics.in_rig(topics.SENSORS, RIG)
    with open(log_path, "w") as log:
        replay = start_node(
            "bag_replay",
            parameters={
                "bag": str(repo_root / BAG),
                "rate": 0.0,
                "wait_for_subscribers": 1,
                "topics": [name for _, name, _ in DATA],
                "remap": [f"{name}:={topics.in_rig(name, RIG)}" for _, name, _ in DATA],
            },
            env=env,
            log=log,
        )
        graph = InProcessGraph(domain)
        try:
            wait_until(lambda: "BLAS threads" in log_path.read_text(), 60, "the replay to start")
            probe = graph.add(
                Probe, subscriptions=[(t, topics.in_rig(n, RIG), q) for t, n, q in DATA]
            )
            graph.start()
            wait_until(lambda: not replay.alive(), 120, "the replay to finish")
            wait_until(lambda: len(probe.received[sensors]) >= expected, 30, "every sample")
        finally:
            replay.stop()
            graph.close()
    assert expected > 0
    assert len(probe.received[sensors]) == expected, log_path.read_text()


def test_a_remap_rcl_cannot_parse_is_one_line(repo_root):
    """docs/bags.md once gave ``"remap:=[/rig/sensors:=/replay/sensors]"``: rcl refuses it."""
    import subprocess

    from sma_nodes.campaign.launcher import installed_executable

    run = subprocess.run(
        [str(installed_executable("bag_replay")), "--ros-args", "-p", f"bag:={repo_root / BAG}",
         "-p", "remap:=[/rig/sensors:=/replay/sensors]"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    assert [line for line in run.stderr.splitlines() if "error:" in line] == [
        run.stderr.strip().splitlines()[-1]
    ]
    assert "rcl refused to start" in run.stderr
