"""The three nodes on one executor: the graph reproduces the offline core exactly."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from sma_msgs_py import topics
from sma_msgs_py.convert import read_damage_report, read_force, read_sensor
from sma_nodes.core.campaign import run_population_trial
from sma_nodes.core.config import CampaignConfig
from sma_nodes.core.design import design_gain
from sma_nodes.core.results import population_summary
from sma_nodes.core.structure import Structure
from sma_nodes.core.trial import noise_levels
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator
from sma_nodes.nodes.sma_controller import SmaController

from .harness import SAMPLE_STREAMS, InProcessGraph, Probe, run_trials, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

SAMPLES, SEED = 1500, 11
CONFIG = CampaignConfig().replace(trial={"samples": SAMPLES, "seed": SEED})
COMMON = {"trial.samples": SAMPLES, "trial.seed": SEED}


@pytest.fixture
def rig():
    graph = InProcessGraph()
    graph.plant = graph.add(PlantSimulator, COMMON)
    graph.controller = graph.add(SmaController, COMMON)
    graph.identifier = graph.add(Identifier)
    graph.probe = graph.add(
        Probe,
        subscriptions=SAMPLE_STREAMS
        + [
            (DiagnosticArray, topics.DAMAGE_REPORT, topics.REPORT_QOS),
        ],
    )
    graph.start()
    yield graph
    graph.close()


def _run(rig, label, population, indices, **plant):
    """Run trials through the graph and wait until the identifier has them all."""
    before = len(rig.identifier.populations.get(label, []))
    run_trials(rig.probe, rig.plant, label, population, indices, **plant)
    wait_until(
        lambda: len(rig.identifier.populations.get(label, [])) == before + len(indices),
        60,
        f"{label} identified",
    )
    return rig.identifier.summary(label)


def _offline(mode, gain, population, indices, config=CONFIG):
    noise = noise_levels(config, mode, gain)
    return population_summary(
        [
            run_population_trial(config, mode, gain, population, i, noise, simulation="stepper")
            for i in indices
        ]
    )


def test_lockstep_open_loop_graph_equals_offline_core(rig):
    healthy = _run(rig, "open_loop/healthy", "healthy", [0, 1])
    damaged = _run(rig, "open_loop/damaged", "damaged", [0, 1], **{"damage.fraction": 0.01})
    for graph, offline in (
        (healthy, _offline("open_loop", None, "healthy", [0, 1])),
        (damaged, _offline("open_loop", None, "damaged", [0, 1])),
    ):
        np.testing.assert_allclose(graph["K_diag"], offline["K_diag"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(graph["K_diag_true"], offline["K_diag_true"], rtol=0, atol=1e-12)
        for g, o in zip(graph["trials"], offline["trials"]):
            for name in ("M", "D", "K"):
                np.testing.assert_allclose(g[name], o[name], rtol=0, atol=1e-12)
    # sim time: one sample every 0.2 s, keyed 0..N-1 within each trial
    sensors = [read_sensor(m, 3) for _, m in rig.probe.received[topics.SENSORS]]
    assert len(sensors) == 4 * SAMPLES
    stamps = np.array([s.stamp_ns for s in sensors])
    np.testing.assert_array_equal(np.diff(stamps), 200_000_000)
    assert [s.key.index for s in sensors[:SAMPLES]] == list(range(SAMPLES))
    # the report compares the two populations and says so
    wait_until(lambda: rig.probe.received[topics.DAMAGE_REPORT], 10, "a damage report")
    report = read_damage_report(rig.probe.received[topics.DAMAGE_REPORT][-1][1])
    assert [e.name for e in report] == ["K11", "K22", "K33"]
    assert (report[2].n_healthy, report[2].n_present) == (2, 2)
    np.testing.assert_allclose(
        report[2].mean_healthy, np.mean(np.array(healthy["K_diag"])[:, 2]), rtol=1e-14
    )


def test_designed_gain_closes_the_loop_exactly_as_offline(rig):
    design = _run(rig, "design", "design", [0, 1])
    response = rig.probe.call(topics.DESIGN_GAIN)
    assert response.success, response.message
    good = [t for t in design["trials"] if t["quality"] != "failed"]
    model = Structure(
        *(np.mean([t[n] for t in good], axis=0) for n in ("M", "D", "K")), B=np.eye(3)
    )
    expected = design_gain(model, 0.2, "full_state", 0.05).gain
    np.testing.assert_array_equal(rig.identifier.design.gain, expected)

    wait_until(
        lambda: rig.controller.designed_mode == "full_state",
        10,
        "the controller to receive the designed gain",
    )
    result = rig.probe.set_remote("sma_controller", mode="full_state", gain_source="topic")
    assert result.successful, result.reason
    closed = _run(rig, "full_state/healthy", "healthy", [0])
    np.testing.assert_allclose(
        closed["K_diag"],
        _offline("full_state", expected, "healthy", [0])["K_diag"],
        rtol=0,
        atol=1e-12,
    )

    # the control law on the messages actually received, for the closed-loop trial
    last_trial = rig.plant.trial_id
    y = {
        s.key.index: s.values
        for s in (read_sensor(m, 3) for _, m in rig.probe.received[topics.SENSORS])
        if s.key.trial == last_trial
    }
    u_c = {
        s.key.index: s.values
        for s in (read_force(m, 3) for _, m in rig.probe.received[topics.EXCITATION])
        if s.key.trial == last_trial
    }
    u = {
        s.key.index: s.values
        for s in (read_force(m, 3) for _, m in rig.probe.received[topics.ACTUATOR])
        if s.key.trial == last_trial
    }
    assert len(y) == len(u_c) == len(u) == SAMPLES
    for k in range(SAMPLES):
        np.testing.assert_allclose(u[k], u_c[k] - expected @ y[k], rtol=0, atol=1e-12)


def test_bad_parameters_are_refused_and_the_old_value_kept(rig):
    cases = [
        (
            "plant_simulator",
            {"damage.fraction": 1.5},
            "damage.fraction out of range",
        ),  # the descriptor's range
        (
            "plant_simulator",
            {"damage.fraction": 1.0},
            "damage.fraction: must be < 1",
        ),  # the schema's open bound
        ("plant_simulator", {"sensors.rate_hz": "fast"}, "Wrong parameter type"),
        ("plant_simulator", {"damage.spring": 7}, "damage.spring: must be in 1..3"),
        ("plant_simulator", {"structure.stiffness": -10.0}, "structure.stiffness: must be > 0"),
        ("plant_simulator", {"mode": "turbo"}, "mode must be one of"),
        ("sma_controller", {"mode": "velocity"}, "mode must be one of"),
        ("sma_controller", {"mode": "position", "gain": [1.0, 2.0]}, "needs 9 finite values"),
    ]
    for node, values, reason in cases:
        result = rig.probe.set_remote(node, **values)
        assert not result.successful, (node, values)
        assert reason in result.reason, result.reason
    assert rig.plant.get_parameter("damage.fraction").value == 0.0
    assert rig.controller.get_parameter("mode").value == "open_loop"
    result = rig.probe.set_remote("plant_simulator", **{"structure.dofs": 4})
    assert not result.successful and "read-only" in result.reason
