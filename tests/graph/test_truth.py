"""A rig without ground truth, one with a malformed truth, and a trial started before the identifier
could hear it: every trial is identified or ends as a record, and every drop shows in a heartbeat."""

import json
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

from sma_msgs_py import labels, topics
from sma_msgs_py.convert import matrices_message, read_damage_report, read_matrices
from sma_nodes.core.campaign import run_population_trial
from sma_nodes.core.config import CampaignConfig
from sma_nodes.core.trial import noise_levels
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from .harness import InProcessGraph, Probe, fresh_domain, heartbeat, run_trials, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES, SEED = 1500, 11
COMMON = {"trial.samples": SAMPLES, "trial.seed": SEED}
CONFIG = CampaignConfig().replace(trial={"samples": SAMPLES, "seed": SEED})
PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)
CONNECTED = {
    "plant_simulator": {"sensors": 2, "trial": 2, "truth": 1},
    "sma_controller": {"commands": 1},
    "identifier": {},
}


class TruthTap:
    """In place of the plant's truth writer: keeps the truth the plant would publish and
    publishes ``change(msg)`` instead (None: nothing, as a real rig)."""

    def __init__(self, publisher, change):
        self._publisher, self._change = publisher, change
        self.withheld = []

    def publish(self, msg: Float64MultiArray):
        self.withheld.append(read_matrices(msg)[1])
        changed = self._change(msg)
        if changed is not None:
            self._publisher.publish(changed)


@pytest.fixture
def rig(request, tmp_path):
    """The three nodes; the plant's truth goes through ``TruthTap(change)``, ``change`` from the
    test's parametrisation."""
    graph = InProcessGraph()
    graph.plant = graph.add(PlantSimulator, COMMON)
    graph.tap = graph.plant._truth_pub = TruthTap(graph.plant._truth_pub, request.param)
    graph.controller = graph.add(SmaController, COMMON)
    graph.results = tmp_path / "results"
    graph.identifier = graph.add(Identifier, {"results_dir": str(graph.results)})
    graph.probe = graph.add(
        Probe, subscriptions=[(DiagnosticArray, topics.DAMAGE_REPORT, topics.REPORT_QOS)]
    )
    graph.start()
    graph.probe.wait_connected(CONNECTED)
    yield graph
    graph.close()


def _run(rig, label, population, indices, **plant):
    """Run trials through the graph and wait until the identifier has stored them all."""
    before = len(_stored(rig, label))
    run_trials(rig.probe, rig.plant, label, population, indices, **plant)
    wait_until(lambda: len(_stored(rig, label)) == before + len(indices), 60, f"{label} stored")


def _stored(rig, label):
    """The stored trial records of ``label``, read back as JSON, in index order."""
    folder = rig.results / label.replace("/", "_")
    return [json.loads(p.read_text()) for p in sorted(folder.glob("trial_*.json"))]


def _offline_K(population, index):
    noise = noise_levels(CONFIG, "open_loop", None)
    return run_population_trial(
        CONFIG, "open_loop", None, population, index, noise, simulation="stepper"
    ).K


@pytest.mark.parametrize("rig", [lambda msg: None], indirect=True)
def test_a_rig_without_truth_gets_every_trial_identified_with_k_true_null(rig):
    _run(rig, "open_loop/healthy", "healthy", [0, 1])
    _run(rig, "open_loop/damaged", "damaged", [0, 1], **{"damage.fraction": 0.01})
    true_K = [m["K"] for m in rig.tap.withheld]  # what the plant knew and did not publish
    assert len(true_K) == 4
    stored = _stored(rig, "open_loop/healthy") + _stored(rig, "open_loop/damaged")
    assert len(stored) == 4
    for record, K, (population, index) in zip(
        stored, true_K, [("healthy", 0), ("healthy", 1), ("damaged", 0), ("damaged", 1)]
    ):
        result = record["result"]
        assert result["K_true"] is None and result["quality"] != "failed"
        # identified exactly as with truth (the offline core), and close to the plant's K
        np.testing.assert_allclose(result["K"], _offline_K(population, index), rtol=0, atol=1e-12)
        assert np.linalg.norm(np.array(result["K"]) - K) / np.linalg.norm(K) < 0.05
    assert rig.identifier.summary("open_loop/healthy")["K_diag_true"] is None
    wait_until(lambda: rig.probe.received[topics.DAMAGE_REPORT], 10, "a damage report")
    _, msg = rig.probe.received[topics.DAMAGE_REPORT][-1]
    assert [e.T_true for e in read_damage_report(msg)] == [None, None, None]
    assert {kv.value for s in msg.status for kv in s.values if kv.key == "T_true"} == {"n/a"}
    # nothing was dropped, and the heartbeat says every counted input is matched
    wait_until(lambda: "records" in heartbeat(rig.probe, "identifier"), 10, "a heartbeat")
    beat = heartbeat(rig.probe, "identifier")
    assert beat["unmatched_inputs"] == 0 and beat["discarded_trials"] == 0
    assert not [key for key in beat if key.startswith("rejected_")]


def _indefinite_K(msg):
    label, m = read_matrices(msg)
    return matrices_message(label, {**m, "K": m["K"] - 25.0 * np.eye(3)})


@pytest.mark.parametrize("rig", [_indefinite_K], indirect=True)
def test_a_malformed_truth_is_rejected_with_its_reason_and_the_trial_identified_without(rig):
    _run(rig, "open_loop/healthy", "healthy", [0])
    (record,) = _stored(rig, "open_loop/healthy")
    assert record["result"]["K_true"] is None
    np.testing.assert_allclose(record["result"]["K"], _offline_K("healthy", 0), rtol=0, atol=1e-12)
    # counted in the identifier's heartbeat, as received over DDS
    wait_until(
        lambda: heartbeat(rig.probe, "identifier").get("rejected_truth_invalid") == 1,
        10,
        "the rejected truth in the identifier's heartbeat",
    )
    assert rig.identifier.rejected.counts == {"truth_invalid": 1}


def test_a_trial_started_before_the_identifier_could_hear_it_ends_as_a_record(tmp_path):
    domain = fresh_domain()
    plant_side = InProcessGraph(domain)
    plant = plant_side.add(PlantSimulator, {**COMMON, "command_timeout_s": 600.0})
    caller = plant_side.add(Probe)
    plant_side.start()
    rig = InProcessGraph(domain)
    try:
        # no controller or identifier exists yet: its "running" and first sample reach no one
        response = caller.call(topics.NEW_TRIAL)
        assert response.success, response.message
        lost = int(response.message)
        rig.controller = rig.add(SmaController, COMMON)
        results = tmp_path / "results"
        rig.identifier = rig.add(Identifier, {"results_dir": str(results)})
        rig.start()
        caller.wait_connected(CONNECTED)
        # the next trial supersedes the unheard one: the plant aborts it, the identifier hears that
        response = caller.call(topics.NEW_TRIAL)
        assert response.success, response.message
        wait_until(lambda: plant.info.state == "complete", 60, "the next trial to complete")
        wait_until(
            lambda: len(rig.identifier.populations.get("open_loop/healthy", [])) == 1,
            60,
            "the next trial identified",
        )
        record = json.loads(
            (results / "open_loop_healthy" / f"invalid_0000_{lost}.json").read_text()
        )
        assert record["info"]["trial"] == lost and record["info"]["state"] == "aborted"
        assert record["reason"] == (
            "aborted by the plant: superseded by a new trial; its start announcement was not "
            "received (nor any sample)"
        )
        wait_until(
            lambda: (
                heartbeat(caller, "identifier").get("rejected_unannounced") == 1
                and heartbeat(caller, "identifier").get("discarded_trials") == 1
            ),
            10,
            "the unheard trial in the identifier's heartbeat",
        )
        # the next trial is whole, with its truth
        ((info, result),) = rig.identifier.populations["open_loop/healthy"]
        assert info.index == 1 and info.trial == int(response.message)
        np.testing.assert_allclose(result.K, _offline_K("healthy", 1), rtol=0, atol=1e-12)
        assert result.K_true is not None
    finally:
        rig.close()
        plant_side.close()


def test_the_controller_and_identifier_run_with_sim_time_when_started_as_documented():
    graph = InProcessGraph()
    try:
        arguments = ["--ros-args", "--params-file", str(PARAMS)]
        for node_class in (SmaController, Identifier):
            node = graph.add(node_class, cli_args=arguments)
            assert node.get_parameter("use_sim_time").value is True, node.get_name()
    finally:
        graph.close()


def test_truth_labels_as_the_docstring_gives_them_are_read():
    label = f"{labels.truth_label(42)}:M,D,K"
    msg = matrices_message(labels.truth_label(42), {n: np.eye(2) for n in "MDK"})
    assert msg.layout.dim[0].label == label
    assert labels.truth_trial(read_matrices(msg)[0]) == 42
