"""Ground truth is optional, and a truth that comes is checked before anything is compared with it."""

import dataclasses

import numpy as np
import pytest

from sma_nodes.core.config import CampaignConfig
from sma_nodes.core.detection import case_elements, what_limits
from sma_nodes.core.errors import StructureError
from sma_nodes.core.results import compare_populations, evaluate_trial, population_summary
from sma_nodes.core.simulate import simulate_trial
from sma_nodes.core.structure import chain_structure, checked_truth
from sma_nodes.core.trial import make_controller, make_plant, noise_levels

CONFIG = CampaignConfig().replace(trial={"samples": 1500, "seed": 5})


def test_a_physical_truth_passes_the_check_unchanged(paper_structure):
    checked = checked_truth(paper_structure.M, paper_structure.D, paper_structure.K, 3)
    for name in ("M", "D", "K"):
        np.testing.assert_array_equal(getattr(checked, name), getattr(paper_structure, name))
    np.testing.assert_array_equal(checked.B, np.eye(3))
    # an undamped truth (D = 0) is positive semi-definite
    checked_truth(paper_structure.M, np.zeros((3, 3)), paper_structure.K, 3)


def _with(structure, name, matrix):
    return {**{n: getattr(structure, n) for n in ("M", "D", "K")}, name: matrix}


@pytest.mark.parametrize(
    "name, change, reason",
    [
        ("K", lambda a: a[:2, :2], r"true K has shape \(2, 2\), the trial has 3 DOF"),
        ("M", lambda a: np.where(np.eye(3) > 0, np.nan, a), "true M has non-finite entries"),
        ("K", lambda a: a + np.triu(np.ones((3, 3)), 1), "true K is not symmetric"),
        ("K", lambda a: a - 25.0 * np.eye(3), "true K is not positive definite"),
        ("M", lambda a: -a, "true M is not positive definite"),
        ("D", lambda a: a - np.eye(3), "true D is not positive semi-definite"),
    ],
)
def test_a_truth_that_is_no_structure_of_the_trial_is_refused_with_its_defect(
    paper_structure, name, change, reason
):
    matrices = _with(paper_structure, name, change(getattr(paper_structure, name)))
    with pytest.raises(StructureError, match=reason):
        checked_truth(matrices["M"], matrices["D"], matrices["K"], 3)


def _recorded_trial(index):
    noise = noise_levels(CONFIG, "open_loop", None)
    truth, plant = make_plant(CONFIG, "healthy", index, *noise)
    controller = make_controller(CONFIG, "open_loop", None, "healthy", index)
    record, _ = simulate_trial(plant, controller, CONFIG.trial.samples, "stepper")
    return truth, record


def test_a_trial_without_truth_is_identified_alike_and_has_no_true_stiffness():
    truth, record = _recorded_trial(0)
    args = (CONFIG, 0, record.excitation, record.displacements)
    known = evaluate_trial(*args, truth, "open_loop", None)
    unknown = evaluate_trial(*args, None, "open_loop", None)
    assert unknown.K_true is None and unknown.to_dict()["K_true"] is None
    np.testing.assert_array_equal(unknown.K, known.K)
    # open loop: the structure's own K (through the sampled model, to round-off)
    np.testing.assert_allclose(known.K_true, truth.K, rtol=1e-12, atol=1e-12)
    error = np.linalg.norm(unknown.K - truth.K) / np.linalg.norm(truth.K)
    assert error < 0.05


def test_populations_without_truth_have_null_truth_statistics():
    results = []
    for index in range(4):
        truth, record = _recorded_trial(index)
        results.append(
            evaluate_trial(
                CONFIG,
                index,
                record.excitation,
                record.displacements,
                truth if index == 0 else None,
                "open_loop",
                None,
            )
        )
    # one trial with truth does not make a population's true statistics
    healthy, present = population_summary(results[:2]), population_summary(results[2:])
    assert healthy["K_diag_true"] is None and present["K_diag_true"] is None
    assert present["K_error_mean"] is None
    assert healthy["K_error_mean"] == pytest.approx(
        np.linalg.norm(results[0].K - results[0].K_true) / np.linalg.norm(results[0].K_true)
    )
    stats = compare_populations(healthy, present)
    assert stats["T_true"] == [None] * 3 and stats["p_true"] == [None] * 3
    assert all(t is not None for t in stats["T"])
    elements = case_elements({"healthy": healthy, "damaged": present, **stats})
    assert all(np.isnan(e["T_true"]) for e in elements)
    assert {what_limits(e["T"], e["T_true"]) for e in elements} == {"no_truth"}
    # with every truth, the same trials keep their true statistics
    full = [dataclasses.replace(r, K_true=chain_structure(1.0, 10.0, dofs=3).K) for r in results]
    assert compare_populations(population_summary(full[:2]), population_summary(full[2:]))[
        "T_true"
    ] == [0.0, 0.0, 0.0]
