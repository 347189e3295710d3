"""Test-side helpers for the node graph: private domains and a recording probe."""

import itertools
import os
import sys
import time
from pathlib import Path

from sensor_msgs.msg import JointState

from sma_msgs_py import topics
from sma_nodes.campaign.client import InProcessGraph as _Graph
from sma_nodes.campaign.client import RigClient, wait_until

__all__ = [
    "SAMPLE_STREAMS",
    "fresh_domain",
    "wait_until",
    "Probe",
    "InProcessGraph",
    "graph_campaign_command",
    "wait_for_stored_trial",
    "heartbeat",
    "run_trials",
]

#: Probe subscriptions to the three sample streams (sensors, excitation, actuator commands).
SAMPLE_STREAMS = [
    (JointState, topics.SENSORS, topics.STREAM_QOS),
    (JointState, topics.EXCITATION, topics.STREAM_QOS),
    (JointState, topics.ACTUATOR, topics.STREAM_QOS),
]

_domains = itertools.count()


def fresh_domain() -> int:
    """A domain id for one test: the session's base plus a counter (ids stay below 233)."""
    return (int(os.environ.get("ROS_DOMAIN_ID", "1")) + next(_domains)) % 200 + 1


def graph_campaign_command(config, out, *options) -> list:
    """``sma-rig campaign --graph --config CONFIG --out OUT [options]`` as this interpreter runs it."""
    command = [sys.executable, "-m", "sma_nodes.cli", "campaign", "--graph"]
    return command + ["--config", str(config), "--out", str(out), *map(str, options)]


def wait_for_stored_trial(driver, out, log, label="open_loop_healthy", timeout=300):
    """Wait until a driver process running into ``out`` has stored a trial of ``label``
    (mid-campaign: the populations before it done); fail with its log's end if it exited."""
    wait_until(
        lambda: driver.poll() is not None or any((out / "trials" / label).glob("trial_*.json")),
        timeout,
        f"a stored {label} trial",
    )
    assert driver.poll() is None, log.read_text()[-3000:]


def run_trials(probe, plant, label, population, indices, **values) -> None:
    """Have an in-process ``plant`` run the trials ``indices`` of ``population`` under ``label``
    (and its parameters ``values``) through ``probe``, each to its completion."""
    result = probe.set_remote(
        "plant_simulator", label=label, population=population, trial_index=indices[0], **values
    )
    assert result.successful, result.reason
    for _ in indices:
        response = probe.call(topics.NEW_TRIAL)
        assert response.success, response.message
        wait_until(lambda: plant.info.state != "running", 60, "the trial to complete")
        assert plant.info.state == "complete"


def heartbeat(probe, node) -> dict:
    """The last /diagnostics key-values ``node`` published, as integers, as ``probe`` heard them."""
    return {
        key: int(value)
        for key, value in probe.heard.get(probe.qualified(node), (0.0, {}))[1].items()
    }


def plant_mid_trial(plant) -> bool:
    """Whether a launched plant_simulator has started a trial that it has not ended, by its log."""
    log = Path(plant.log.name).read_text()
    return log.count(" started:") > log.count(" complete at ") + log.count(" aborted at ")


class InProcessGraph(_Graph):
    """The product's in-process graph, on a fresh domain unless one is given."""

    def __init__(self, domain_id=None):
        super().__init__(fresh_domain() if domain_id is None else domain_id)


class Probe(RigClient):
    """A rig client that also records every message of the given topics, with its arrival time."""

    def __init__(self, context, subscriptions=()):
        super().__init__(context, "test_probe")
        self.received = {}
        self.subscriptions_by_topic = {}
        for msg_type, topic, qos in subscriptions:
            self.received[topic] = []
            callback = lambda msg, t=topic: self.received[t].append((time.monotonic(), msg))  # noqa: E731
            self.subscriptions_by_topic[topic] = self.create_subscription(
                msg_type, topic, callback, qos
            )

    def matched(self, topic_names) -> bool:
        """Whether each of the probe's subscriptions to ``topic_names`` has matched a writer (reader side)."""
        return all(self.subscriptions_by_topic[t].get_publisher_count() >= 1 for t in topic_names)
