"""The rig split over two hosts (network namespaces): the plant on one, the controller, the
identifier and an attached driver on the other. Equal to the offline campaign, with multicast
discovery and with static peers, and through a 3 s cut of the plant host's link.
"""

import json
import os
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.campaign.launcher import node_command, write_params_file
from sma_nodes.core.experiment.config import load_config
from sma_nodes.core.experiment.offline_campaign import run_campaign

from ..agreement import assert_results_agree
from .harness import fresh_domain, graph_campaign_command, wait_for_stored_trial
from .hosts import discovery_env, hosts_for_test

pytestmark = pytest.mark.slow

PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)
SMALL = "trial: {samples: 1500, trials: 3, seed: 9}\ncontrol: {cases: [open_loop, position]}\n"
PLANT_HOST, LAB_HOST = 0, 1
# samples already in the identifier's queue when a link goes down are recorded after the cut
QUEUED_S = 1.5


class SplitRig:
    """The plant on host 0; the controller, the identifier (with its own store) and the driver on host 1."""

    def __init__(self, tmp_path, discovery):
        self.hosts = hosts_for_test(2)
        self.tmp = tmp_path
        peers = {
            PLANT_HOST: [self.hosts.addresses[LAB_HOST]],
            LAB_HOST: [self.hosts.addresses[PLANT_HOST]],
        }
        base = {
            k: v
            for k, v in os.environ.items()
            if not k.startswith(("ROS_AUTOMATIC_DISCOVERY", "ROS_STATIC"))
        }
        base["ROS_DOMAIN_ID"] = str(fresh_domain())
        self.env = {
            host: {**base, **discovery_env(discovery, peers[host])}
            for host in (PLANT_HOST, LAB_HOST)
        }
        station = tmp_path / "identifier_host"
        own = write_params_file(
            tmp_path / "own.yaml",
            per_node={
                "identifier": {
                    "record_dir": str(station / "bags"),
                    "results_dir": str(station / "trials"),
                    "campaign": "split",
                },
                "plant_simulator": {"command_timeout_s": 15.0},
            },
        )
        self.bags = station / "bags"
        self.logs = {}
        for name, host in (
            ("plant_simulator", PLANT_HOST),
            ("sma_controller", LAB_HOST),
            ("identifier", LAB_HOST),
        ):
            self.logs[name] = open(tmp_path / f"{name}.log", "w")
            args = node_command(name, (PARAMS, own))
            self.hosts.popen(
                host,
                args,
                env=self.env[host],
                stdout=self.logs[name],
                stderr=self.logs[name],
                stdin=None,
            )

    def campaign(self, config, out, wait_s=60):
        """The attached driver on the lab host (a process there, as a user would run it)."""
        args = graph_campaign_command(config, out, "--attach", "--wait-s", wait_s)
        self.driver_log = open(self.tmp / "driver.log", "w")
        return self.hosts.popen(
            LAB_HOST, args, env=self.env[LAB_HOST], stdout=self.driver_log, stderr=self.driver_log
        )

    def close(self):
        self.hosts.close()
        for log in self.logs.values():
            log.close()


@pytest.fixture
def split_rig(tmp_path):
    rigs = []

    def make(discovery):
        rigs.append(SplitRig(tmp_path, discovery))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


def _small_config(tmp_path):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    return config, run_campaign(load_config(config), simulation="stepper")


def _assert_bags_whole(bags: Path):
    directories = [p for p in bags.iterdir() if (p / "metadata.yaml").is_file()]
    with AnyReader(directories) as reader:
        assert sum(1 for _ in reader.messages()) > 0
    for directory in directories:
        bag = open_bag(directory)
        for summary in bag.files:
            if summary.trial is not None and summary.trial.status == "ok":
                for topic in topics.SAMPLE_TOPICS:
                    assert summary.topic_counts.get(topic) == 1500, (
                        directory.name,
                        summary.path.name,
                        topic,
                        summary.topic_counts,
                    )


@pytest.mark.parametrize("discovery", ["default", "static_peers"])
def test_split_rig_campaign_equals_offline(tmp_path, split_rig, discovery):
    config, offline = _small_config(tmp_path)
    rig = split_rig(discovery)
    out = tmp_path / "driver"
    driver = rig.campaign(config, out)
    assert driver.wait(600) == 0, (tmp_path / "driver.log").read_text()[-3000:]
    document = json.loads((out / "results.json").read_text())
    assert document["graph"]["attached"] is True
    assert_results_agree(document, offline)
    _assert_bags_whole(rig.bags)


def test_split_rig_survives_a_3_s_link_cut(tmp_path, split_rig, fault_tally):
    config, offline = _small_config(tmp_path)
    rig = split_rig("default")
    out = tmp_path / "driver"
    driver = rig.campaign(config, out)
    # mid-campaign: the design population done, a trial of the next one running
    wait_for_stored_trial(driver, out, tmp_path / "driver.log")
    cut_ns = time.time_ns()
    rig.hosts.set_link(PLANT_HOST, up=False)
    time.sleep(3.0)
    rig.hosts.set_link(PLANT_HOST, up=True)
    restored_ns = time.time_ns()
    assert driver.wait(600) == 0, (tmp_path / "driver.log").read_text()[-3000:]
    document = json.loads((out / "results.json").read_text())
    assert_results_agree(document, offline)
    _assert_bags_whole(rig.bags)

    # nothing crossed the link while it was down: the identifier recorded no sensor sample in
    # the cut (past the samples still queued in it when the link went down), and some after it
    times = _sensor_log_times(rig.bags)
    inside = [t for t in times if cut_ns + QUEUED_S * 1e9 <= t <= restored_ns]
    assert not inside and times[-1] > restored_ns, (len(inside), cut_ns, restored_ns, times[-1])
    before, after = max(t for t in times if t < restored_ns), min(t for t in times if t > cut_ns)
    print(
        f"link down {(restored_ns - cut_ns) / 1e9:.1f} s; last sample before link-up "
        f"{(before - cut_ns) / 1e9:+.2f} s from the cut, first after the cut "
        f"{(after - restored_ns) / 1e9:+.2f} s from link-up; trials run again: "
        f"{(tmp_path / 'driver.log').read_text().count('lost (')}"
    )
    fault_tally["faults survived"] += 1


def _sensor_log_times(bags: Path) -> list:
    """The log times of every recorded sensor sample, sorted."""
    directories = [p for p in bags.iterdir() if (p / "metadata.yaml").is_file()]
    with AnyReader(directories) as reader:
        connections = [c for c in reader.connections if c.topic == topics.SENSORS]
        return sorted(timestamp for _, timestamp, _ in reader.messages(connections=connections))
