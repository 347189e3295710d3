"""A graph campaign on a layout other than today's equals the offline one (issue 27 item 5).

The plant emulates the config's layout and declares it in every trial announcement; the controller
(open loop) and the identifier take it from there, the accelerations on ``/rig/accelerations``.
"""

import json
import os
import subprocess

import numpy as np
import pytest

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.core.experiment.config import load_config
from sma_nodes.core.experiment.offline_campaign import run_campaign
from sma_nodes.identifier.offline import identify_bags

from ..agreement import assert_results_agree
from .harness import fresh_domain, graph_campaign_command

pytestmark = pytest.mark.slow  # multi-node ROS graph

BASE = (
    "trial: {samples: 1500, trials: 3, seed: 9}\ncontrol: {cases: [open_loop]}\n"
    "structure: {scatter: fixed}\n"
)
LAYOUTS = {
    "accelerometers_one_shaker": (
        "sensors: {channels: [[1, acceleration], [2, acceleration], [3, acceleration]]}\n"
        "actuators: {dofs: [3]}\n"
    ),
    "mixed": "sensors: {channels: [[1, displacement], [2, displacement], [3, acceleration]]}\n",
}


def _graph_campaign(config, out) -> dict:
    """``results.json`` of ``sma-rig campaign --graph`` of ``config`` into ``out``."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    run = subprocess.run(
        graph_campaign_command(config, out, "--domain-id", fresh_domain()),
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def _relative_error(identified, true):
    return np.linalg.norm(np.subtract(identified, true)) / np.linalg.norm(true)


@pytest.mark.parametrize("name", LAYOUTS)
def test_a_graph_campaign_on_a_layout_equals_the_offline_one(tmp_path, name):
    config = tmp_path / f"{name}.yaml"
    config.write_text(BASE + LAYOUTS[name])
    offline = run_campaign(load_config(config), simulation="stepper")
    out = tmp_path / "graph"
    document = _graph_campaign(config, out)
    assert document["layout"] == offline["layout"]
    assert_results_agree(document, offline)
    # every trial identified from the layout the plant announced, near its truth (a sanity
    # bound, 10x the largest error the first run measured: the agreement above is the check)
    layout = load_config(config).layout
    for label in ("design", "open_loop_healthy", "open_loop_damaged"):
        trials = sorted((out / "trials" / label).glob("trial_*.json"))
        assert len(trials) == 3, label
        for path in trials:
            stored = json.loads(path.read_text())
            info, result = stored["info"], stored["result"]
            assert info["sensors"] == ",".join(f"{d}:{k}" for d, k in layout.channels)
            assert info["actuators"] == ",".join(map(str, layout.actuators))
            assert result["quality"] != "failed", (label, result["note"])
            K_true = np.array(result["K_true"])
            errors = {
                "M": _relative_error(result["M"], np.eye(3)),
                "K": _relative_error(result["K"], K_true),
            }
            print(name, path.parent.name, path.stem, {k: f"{v:.2e}" for k, v in errors.items()})
            assert max(errors.values()) < 5e-2, (label, errors)
    print(name, document["layout"]["statement"])
    # the bags carry the accelerations, and re-identify to the graph's results
    for label in ("design", "open_loop_healthy", "open_loop_damaged"):
        bag = open_bag(out / "bags" / f"paper__{label}")
        assert bag.topics[topics.ACCELERATIONS].message_count == 3 * 1500, label
        assert [t.status for t in bag.trials] == ["ok"] * 3, label
    reidentified = identify_bags(
        [out / "bags"],
        load_config(config).replace(sensors={"channels": None}, actuators={"dofs": None}),
    )
    assert_results_agree(reidentified, document)


def test_a_graph_campaign_of_an_accelerometer_loop_equals_the_offline_one(tmp_path):
    """every_channel on accelerometers at every mass and one actuator: the driver designs the
    compensated gain, the controller pairs each sample's two messages, and results.json is the
    offline stepper campaign's."""
    config = tmp_path / "every_channel.yaml"
    config.write_text(
        "trial: {samples: 1000, trials: 2, seed: 9}\nstructure: {scatter: fixed}\n"
        "control: {cases: [open_loop, every_channel], target_mass_factor: 2.0}\n"
        + LAYOUTS["accelerometers_one_shaker"]
    )
    offline = run_campaign(load_config(config), simulation="stepper")
    out = tmp_path / "graph"
    document = _graph_campaign(config, out)
    assert np.shape(document["design"]["gains"]["every_channel"]) == (1, 4)  # compensated
    assert_results_agree(document, offline)
