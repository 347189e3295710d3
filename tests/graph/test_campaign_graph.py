"""The campaign driver through the node graph: equal to the offline campaign, and resumable."""

import json
import os
import signal
import subprocess

import pytest

from sma_nodes.core.experiment.config import load_config
from sma_nodes.core.experiment.offline_campaign import run_campaign

from ..agreement import assert_results_agree
from .harness import fresh_domain, graph_campaign_command, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

SMALL = "trial: {samples: 1500, trials: 3, seed: 9}\ncontrol: {cases: [open_loop, position]}\n"


def _campaign(config, out, **popen):
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    args = graph_campaign_command(config, out, "--domain-id", fresh_domain())
    return subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen
    )


def test_graph_campaign_equals_offline_and_resumes_after_an_interrupt(tmp_path):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    offline = run_campaign(load_config(config), simulation="stepper")
    out = tmp_path / "graph"

    # interrupt the first run (Ctrl-C) once the design population is done
    design = out / "trials" / "design"
    with _campaign(config, out) as first:
        try:
            wait_until(
                lambda: first.poll() is None and len(list(design.glob("trial_*.json"))) == 3,
                180,
                "the design population",
            )
        finally:
            first.send_signal(signal.SIGINT)
            first.communicate(timeout=60)
    assert first.returncode == 130
    stored = {p.name: p.stat().st_mtime_ns for p in design.glob("trial_*.json")}

    with _campaign(config, out) as second:
        try:
            stdout, stderr = second.communicate(timeout=600)
        finally:
            second.kill()
    assert second.returncode == 0, stderr
    # completed trials were not run again
    assert {p.name: p.stat().st_mtime_ns for p in design.glob("trial_*.json")} == stored
    document = json.loads((out / "results.json").read_text())
    assert_results_agree(document, offline)
    assert "results in" in stdout and "report in" in stdout
    assert (out / "report" / "report.md").is_file()
    # every population has its bag, every trial a closed file
    from sma_nodes.bag import open_bag

    for label in (
        "design",
        "open_loop_healthy",
        "open_loop_damaged",
        "position_healthy",
        "position_damaged",
    ):
        bag = open_bag(out / "bags" / f"paper__{label}")
        assert [t.status for t in bag.trials].count("ok") == 3, label
