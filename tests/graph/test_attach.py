"""``sma-rig campaign --graph --attach``: refusals of bad input, one line and exit 2 each."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sma_nodes.campaign.launcher import start_node, write_params_file
from sma_nodes.core.experiment.config import load_config
from sma_nodes.core.experiment.offline_campaign import run_campaign

from .harness import fresh_domain, graph_campaign_command, wait_until

pytestmark = pytest.mark.slow

PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)
NODES = ("plant_simulator", "sma_controller", "identifier")


def _attach(tmp_path, domain, *extra):
    config = tmp_path / "small.yaml"
    config.write_text("trial: {samples: 300, trials: 2}\ncontrol: {cases: [open_loop]}\n")
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    args = graph_campaign_command(config, tmp_path / "out", "--attach", *extra)
    return subprocess.run(
        args, env=env, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL
    )


def _one_error_line(run):
    assert run.returncode == 2, (run.returncode, run.stderr)
    errors = [line for line in run.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in run.stderr, run.stderr
    return errors[0]


def test_attach_with_no_nodes_on_the_domain_says_so(tmp_path):
    line = _one_error_line(_attach(tmp_path, fresh_domain(), "--wait-s", "2"))
    assert (
        "no plant_simulator or sma_controller or identifier" in line and "ROS_STATIC_PEERS" in line
    ), line


@pytest.mark.parametrize("extra", [("--wait-s", "0"), ("--wait-s", "-3")])
def test_attach_refuses_a_bad_wait(tmp_path, extra):
    assert "--wait-s must be positive" in _one_error_line(_attach(tmp_path, fresh_domain(), *extra))


def test_attach_needs_graph(tmp_path):
    config = tmp_path / "small.yaml"
    config.write_text("trial: {samples: 300, trials: 2}\n")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "sma_nodes.cli",
            "campaign",
            "--attach",
            "--config",
            str(config),
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "give --graph too" in _one_error_line(run)


def test_attach_names_a_read_only_parameter_that_differs(tmp_path):
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    four = write_params_file(
        tmp_path / "four.yaml",
        {"structure.dofs": 4, "structure.mass": [1.0] * 4, "structure.stiffness": [10.0] * 4},
    )
    processes = []
    try:
        for name in NODES:
            log = open(tmp_path / f"{name}.log", "w")
            processes.append(start_node(name, (PARAMS, four), env=env, log=log))
        line = _one_error_line(_attach(tmp_path, domain))
    finally:
        codes = [p.stop() for p in processes]
    assert "read-only parameter structure.dofs is 4 there but 3 in the config" in line, line
    assert line.split("error: ")[1].split(":")[0] in [f"rig/{name}" for name in NODES], line
    assert codes == [0, 0, 0]


def test_attached_driver_waits_for_a_lost_node_stops_after_its_wait_and_resumes(
    tmp_path, fault_tally
):
    """A killed plant that a supervisor restarts: the lost trial is run again. One that stays
    dead: the driver stops after --wait-s, keeps what is stored, and the same command resumes."""
    config = tmp_path / "small.yaml"
    config.write_text("trial: {samples: 1500, trials: 3, seed: 9}\ncontrol: {cases: [open_loop]}\n")
    offline = run_campaign(load_config(config), simulation="stepper")
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    station = write_params_file(
        tmp_path / "station.yaml",
        per_node={
            "identifier": {
                "record_dir": str(tmp_path / "station" / "bags"),
                "results_dir": str(tmp_path / "station" / "trials"),
            }
        },
    )
    logs = {name: open(tmp_path / f"{name}.log", "a") for name in NODES}
    nodes = {name: start_node(name, (PARAMS, station), env=env, log=logs[name]) for name in NODES}
    out = tmp_path / "out"
    args = graph_campaign_command(config, out, "--attach", "--wait-s", 15)

    def stored(label):
        return len(list((out / "trials" / label).glob("trial_*.json")))

    try:
        with open(tmp_path / "driver_1.log", "w") as log:
            driver = subprocess.Popen(
                args, env=env, stdout=log, stderr=log, stdin=subprocess.DEVNULL
            )
            wait_until(
                lambda: driver.poll() is not None or stored("design") >= 1,
                120,
                "a stored design trial",
            )
            nodes["plant_simulator"].kill()
            wait_until(
                lambda: (
                    driver.poll() is not None
                    or "plant_simulator is lost" in (tmp_path / "driver_1.log").read_text()
                ),
                60,
                "the driver to miss the plant",
            )
            nodes["plant_simulator"] = start_node(
                "plant_simulator", (PARAMS, station), env=env, log=logs["plant_simulator"]
            )
            wait_until(
                lambda: driver.poll() is not None or stored("open_loop_healthy") >= 1,
                180,
                "a healthy trial after the restart",
            )
            nodes["plant_simulator"].kill()  # and no supervisor this time
            code = driver.wait(120)
        first = (tmp_path / "driver_1.log").read_text()
        assert code == 2, first[-3000:]
        assert (
            "plant_simulator did not come back within 15 s" in first and "Traceback" not in first
        ), first[-3000:]
        kept = {label: stored(label) for label in ("design", "open_loop_healthy")}
        assert kept["design"] == 3 and kept["open_loop_healthy"] >= 1, kept

        nodes["plant_simulator"] = start_node(
            "plant_simulator", (PARAMS, station), env=env, log=logs["plant_simulator"]
        )
        second = subprocess.run(
            args, env=env, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL
        )
        assert second.returncode == 0, second.stderr[-3000:]
    finally:
        for process in nodes.values():
            process.stop()
        for log in logs.values():
            log.close()
    document = json.loads((out / "results.json").read_text())
    for population in ("healthy", "damaged"):
        assert (
            document["cases"]["open_loop"][population]["K_diag"]
            == offline["cases"]["open_loop"][population]["K_diag"]
        )
    fault_tally["faults survived"] += 2


def test_attach_refuses_two_nodes_of_one_name(tmp_path):
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    station = write_params_file(
        tmp_path / "station.yaml",
        per_node={"identifier": {"results_dir": str(tmp_path / "station")}},
    )
    processes = []
    try:
        for name in NODES + ("plant_simulator",):
            processes.append(
                start_node(
                    name,
                    (PARAMS, station),
                    env=env,
                    log=open(tmp_path / f"{name}_{len(processes)}.log", "w"),
                )
            )
        line = _one_error_line(_attach(tmp_path, domain))
    finally:
        for process in processes:
            process.stop()
    assert "two plant_simulator nodes speak for rig rig on ROS_DOMAIN_ID" in line, line
