"""Several rigs in one campaign: the trials farmed out to whichever rig is free, the results
those of the offline campaign whatever the number of rigs, and a rig that dies or drops out
replaced by the others. Bad rig settings: one line and exit 2 each."""

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.campaign.driver import GraphCampaign
from sma_nodes.campaign.launcher import node_command, start_node, write_params_file
from sma_nodes.core.experiment.config import load_config
from sma_nodes.core.experiment.offline_campaign import run_campaign
from sma_nodes.identifier.offline import identify_bags

from ..agreement import assert_results_agree
from .harness import (
    fresh_domain,
    graph_campaign_command,
    plant_mid_trial,
    wait_for_stored_trial,
    wait_until,
)
from .hosts import discovery_env, hosts_for_test
from .test_attach import _one_error_line
from .test_campaign_graph import SMALL

NODES = ("plant_simulator", "sma_controller", "identifier")
PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)


def _small(tmp_path):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    return config, run_campaign(load_config(config), simulation="stepper")


def _cli(tmp_path, *extra, timeout=60):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    env = {**os.environ, "ROS_DOMAIN_ID": str(fresh_domain())}
    return subprocess.run(
        graph_campaign_command(config, tmp_path / "out", *extra),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--rigs", "0"), "--rigs must be at least 1, got 0"),
        (("--rigs", "-2"), "--rigs must be at least 1, got -2"),
        (("--rig-ids", "rig1,rig2,rig1"), "rig id rig1 given twice"),
        (("--rig-ids", "rig1,2nd"), "rig id '2nd' is not a one-level ROS namespace"),
        (("--rig-ids", "lab/rig1"), "rig id 'lab/rig1' is not a one-level ROS namespace"),
        (("--rigs", "3", "--rig-ids", "a,b"), "--rigs 3 but 2 rig id(s)"),
        (("--attach", "--rigs", "2"), "with --attach name the running ones with --rig-ids"),
    ],
)
def test_bad_rig_settings_are_refused(tmp_path, extra, message):
    assert message in _one_error_line(_cli(tmp_path, *extra))


def test_rigs_need_the_graph(tmp_path):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    args = graph_campaign_command(config, tmp_path / "out", "--rigs", "2")
    args.remove("--graph")
    run = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert "give --graph too" in _one_error_line(run)


@pytest.mark.slow
def test_attach_to_an_unknown_rig_says_which_it_missed(tmp_path):
    line = _one_error_line(_cli(tmp_path, "--attach", "--rig-ids", "rig9", "--wait-s", "2"))
    assert "no rig9/plant_simulator or rig9/sma_controller or rig9/identifier" in line, line


@pytest.mark.slow
def test_a_node_in_a_rig_without_its_own_clock_refuses_to_start(tmp_path):
    args = node_command("plant_simulator", (PARAMS,))
    args += ["-r", "__ns:=/rig2"]
    run = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert "-r /clock:=/rig2/clock" in run.stderr and "Traceback" not in run.stderr, run.stderr


def _assert_rig_bags(out, rig_ids):
    """Every rig recorded its own bags under its own names, and rosbags reads them all."""
    for rig in rig_ids:
        directories = sorted(p.parent for p in (out / rig / "bags").glob("*/metadata.yaml"))
        assert len(directories) == 5, (rig, directories)
        with AnyReader(directories) as reader:
            names = {c.topic for c in reader.connections}
        assert topics.in_rig(topics.SENSORS, rig) in names and topics.SENSORS not in names, names
        assert topics.in_rig(topics.CLOCK, rig) in names, names
        for directory in directories:
            assert open_bag(directory).custom_data["rig_id"] == rig


@pytest.mark.slow
def test_three_rigs_equal_the_offline_campaign(tmp_path):
    config, offline = _small(tmp_path)
    out = tmp_path / "out"
    run = subprocess.run(
        graph_campaign_command(config, out, "--rigs", 3, "--domain-id", fresh_domain()),
        capture_output=True,
        text=True,
        timeout=900,
        stdin=subprocess.DEVNULL,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    document = json.loads((out / "results.json").read_text())
    assert_results_agree(document, offline)
    ran = {rig: entry["trials_run"] for rig, entry in document["graph"]["rigs"].items()}
    assert sorted(ran) == ["rig1", "rig2", "rig3"] and sum(ran.values()) == 15, ran
    assert all(count >= 1 for count in ran.values()), ran
    _assert_rig_bags(out, ran)
    # offline, every rig's bags together: the campaign's numbers again
    reidentified = identify_bags([out / rig / "bags" for rig in ran], load_config(config))
    for case, entry in document["cases"].items():
        for population in ("healthy", "damaged"):
            assert reidentified["cases"][case][population]["K_diag"] == entry[population]["K_diag"]


@pytest.mark.slow
def test_a_killed_rig_node_hands_its_trial_to_another_rig(tmp_path, fault_tally):
    """SIGKILL rig1's plant mid-trial: the lost trial goes back to the queue, rig2 can take it,
    rig1's plant is restarted, and the results still equal the offline campaign."""
    config, offline = _small(tmp_path)
    driver = GraphCampaign(
        load_config(config),
        tmp_path / "out",
        domain_id=fresh_domain(),
        rigs=["rig1", "rig2"],
        trial_timeout=120,
    )
    killed, killers = threading.Event(), []

    def kill_during_a_trial_on_rig1():
        # rig2 may run the next trials while rig1 is still being set up: wait for one on rig1
        plant = driver.processes["rig1/plant_simulator"]
        wait_until(lambda: plant_mid_trial(plant), 300, "a trial under way on rig1")
        os.kill(plant.pid, signal.SIGKILL)
        killed.set()

    def kill_once(case, population, done, trials, *_):
        if population == "healthy" and done == 1 and not killers:
            killers.append(threading.Thread(target=kill_during_a_trial_on_rig1))
            killers[-1].start()

    driver.progress = kill_once
    try:
        document = driver.run()
    finally:
        for thread in killers:
            thread.join()
        codes = driver.stop()
    assert killed.is_set()
    assert "rig1/plant_simulator died" in {reason for _, _, reason in driver.retried}, (
        driver.retried
    )
    assert_results_agree(document, offline)
    assert all(code == 0 for code in codes.values()), codes
    fault_tally["faults survived"] += 1


def _own_parameters(tmp_path, station, rigs):
    """Each rig's identifier storage on its own host (an attached driver never pushes it)."""
    identifiers = {
        f"/{rig}/identifier": {
            "record_dir": str(station / rig / "bags"),
            "results_dir": str(station / rig / "trials"),
            "campaign": "rigs",
        }
        for rig in rigs
    }
    return write_params_file(
        tmp_path / "own.yaml",
        per_node={**identifiers, "plant_simulator": {"command_timeout_s": 15.0}},
    )


@pytest.mark.slow
def test_an_attached_rig_that_does_not_come_back_leaves_and_the_others_finish(
    tmp_path, fault_tally
):
    """Two attached rigs; rig2's plant is killed for good: after --wait-s rig2 leaves the
    campaign, rig1 runs the rest, and the results equal the offline campaign."""
    config, offline = _small(tmp_path)
    env = {**os.environ, "ROS_DOMAIN_ID": str(fresh_domain())}
    own = _own_parameters(tmp_path, tmp_path / "station", ("rig1", "rig2"))
    nodes, logs = {}, []
    try:
        for rig in ("rig1", "rig2"):
            for name in NODES:
                logs.append(open(tmp_path / f"{rig}_{name}.log", "w"))
                nodes[f"{rig}/{name}"] = start_node(
                    name, (PARAMS, own), env=env, log=logs[-1], rig=rig
                )
        out = tmp_path / "driver"
        driver_log = tmp_path / "driver.log"
        args = graph_campaign_command(
            config, out, "--attach", "--rig-ids", "rig1,rig2", "--wait-s", 5
        )
        with open(driver_log, "w") as log:
            driver = subprocess.Popen(args, env=env, stdout=log, stderr=log)
            wait_for_stored_trial(driver, out, driver_log)
            nodes["rig2/plant_simulator"].kill()
            code = driver.wait(600)
    finally:
        codes = {name: process.stop() for name, process in nodes.items()}
        for log in logs:
            log.close()
    text = driver_log.read_text()
    assert code == 0, text[-3000:]
    assert "rig /rig2 leaves the campaign: rig2/plant_simulator did not come back" in text, text
    document = json.loads((out / "results.json").read_text())
    assert_results_agree(document, offline)
    assert sorted(document["graph"]["rigs"]) == ["rig1"], document["graph"]
    assert "rig2/plant_simulator did not come back" in document["graph"]["left"]["rig2"]
    assert all(c == 0 for name, c in codes.items() if name != "rig2/plant_simulator"), codes
    fault_tally["faults survived"] += 1


@pytest.mark.slow
def test_two_rigs_on_two_hosts_equal_offline_through_a_rig_host_cut(tmp_path, fault_tally):
    """Host 0 runs rig1's plant and controller, host 1 rig2's; host 2 (the workstation) both
    identifiers and the attached driver. Host 0's link goes down for 8 s mid-campaign: longer
    than the driver waits for a heartbeat (5 s), shorter than the DDS lease (20 s)."""
    config, offline = _small(tmp_path)
    hosts = hosts_for_test(3)
    base = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("ROS_AUTOMATIC_DISCOVERY", "ROS_STATIC"))
    }
    env = {**base, "ROS_DOMAIN_ID": str(fresh_domain()), **discovery_env("default")}
    station = tmp_path / "workstation"
    own = _own_parameters(tmp_path, station, ("rig1", "rig2"))
    logs = []
    try:
        for host, rig, name in (
            (0, "rig1", "plant_simulator"),
            (0, "rig1", "sma_controller"),
            (1, "rig2", "plant_simulator"),
            (1, "rig2", "sma_controller"),
            (2, "rig1", "identifier"),
            (2, "rig2", "identifier"),
        ):
            logs.append(open(tmp_path / f"{rig}_{name}.log", "w"))
            hosts.popen(
                host,
                node_command(name, (PARAMS, own), rig=rig),
                env=env,
                stdout=logs[-1],
                stderr=logs[-1],
            )
        out = tmp_path / "driver"
        logs.append(open(tmp_path / "driver.log", "w"))
        args = graph_campaign_command(
            config, out, "--attach", "--rig-ids", "rig1,rig2", "--wait-s", 60
        )
        driver = hosts.popen(2, args, env=env, stdout=logs[-1], stderr=logs[-1])
        driver_log = tmp_path / "driver.log"
        wait_for_stored_trial(driver, out, driver_log)
        hosts.set_link(0, up=False)
        time.sleep(8.0)
        hosts.set_link(0, up=True)
        restored = time.monotonic()
        assert driver.wait(600) == 0, driver_log.read_text()[-3000:]
        finished = time.monotonic()
    finally:
        hosts.close()
        for log in logs:
            log.close()
    text = driver_log.read_text()
    document = json.loads((out / "results.json").read_text())
    assert_results_agree(document, offline)
    ran = {rig: entry["trials_run"] for rig, entry in document["graph"]["rigs"].items()}
    assert sorted(ran) == ["rig1", "rig2"] and all(n >= 1 for n in ran.values()), ran
    # the cut was seen, in a trial or while rig1 was being set up, and rig1 came back
    lost = [line for line in text.splitlines() if "is lost; waiting" in line]
    assert lost and all("rig1/" in line for line in lost), text[-3000:]
    assert not document["graph"]["left"], text[-3000:]
    for rig in ("rig1", "rig2"):
        directories = sorted(p.parent for p in (station / rig / "bags").glob("*/metadata.yaml"))
        with AnyReader(directories) as reader:
            assert any(c.topic == topics.in_rig(topics.SENSORS, rig) for c in reader.connections)
    print(
        f"trials run per rig {ran}; trials lost and run again: {text.count('lost on /')}; "
        f"campaign finished {finished - restored:.1f} s after link-up"
    )
    fault_tally["faults survived"] += 1
