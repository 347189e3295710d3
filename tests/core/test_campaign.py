"""The paper's experiment, offline, held against the issue's acceptance figures.

Each fixture runs one whole campaign (20 + 20 trials of 10,000 samples per
population) once for the module.
"""

import numpy as np
import pytest

from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import default_jobs, run_campaign

pytestmark = pytest.mark.slow  # full paper campaigns

DIAGONAL = ("K11", "K22", "K33")


@pytest.fixture(scope="module")
def paper():
    return run_campaign(CampaignConfig(), jobs=default_jobs(), simulation="block")


@pytest.fixture(scope="module")
def fixed_structure():
    return run_campaign(
        CampaignConfig().replace(structure={"scatter": "fixed"}),
        jobs=default_jobs(),
        simulation="block",
    )


def _healthy_open_loop_trials(document):
    trials = (
        document["design"]["population"]["trials"]
        + document["cases"]["open_loop"]["healthy"]["trials"]
    )
    return [t for t in trials if t["quality"] != "failed"]


def test_paper_setup_healthy_open_loop_accuracy(paper):
    trials = _healthy_open_loop_trials(paper)
    assert len(trials) == 40
    errors = [
        np.linalg.norm(np.subtract(t["K"], t["K_true"])) / np.linalg.norm(t["K_true"])
        for t in trials
    ]
    assert np.mean(errors) <= 0.003
    masses = np.array([np.diag(t["M"]) for t in trials])
    assert np.all(np.abs(masses - 1.0) <= 0.005)
    fallbacks = sum(t["quality"] == "fallback" for t in trials)
    assert fallbacks < 0.05 * len(trials)


def test_paper_setup_t_is_close_to_t_true_in_closed_loop(paper):
    for case in ("full_state", "position"):
        result = paper["cases"][case]
        difference = np.abs(np.subtract(result["T"], result["T_true"]))
        assert np.all(difference <= 1.0), (case, result["T"], result["T_true"])


def test_paper_setup_designs_reach_their_stiffness(paper):
    for mode, achieved in paper["design"]["achieved"].items():
        assert achieved["stiffness_error"] < 0.01, mode
        assert achieved["spectral_radius"] < 1.0, mode


def test_paper_setup_damage_is_seen_on_k33(paper):
    for case, result in paper["cases"].items():
        assert result["T"][2] > 2.0, case
        assert abs(result["T"][0]) < 3.0, case


def test_fixed_structure_closed_loop_enhances_t(fixed_structure):
    cases = fixed_structure["cases"]
    open_T = np.array(cases["open_loop"]["T"])
    for case in ("full_state", "position"):
        T = np.array(cases[case]["T"])
        assert np.all(T[1:] >= 2.5 * open_T[1:]), (case, T, open_T)
    for case, result in cases.items():
        assert abs(result["T"][0]) < 3.0, case


def test_results_document_has_the_schema(paper):
    assert set(paper) >= {"config", "design", "cases"}
    assert paper["simulation"] == {"method": "block", "stepper_fallbacks": 0}
    assert set(paper["design"]) >= {"M", "D", "K", "gains"}
    assert np.shape(paper["design"]["gains"]["full_state"]) == (3, 6)
    assert np.shape(paper["design"]["gains"]["position"]) == (3, 3)
    for case in ("open_loop", "full_state", "position"):
        result = paper["cases"][case]
        for population in ("healthy", "damaged"):
            assert np.shape(result[population]["K_diag"]) == (20, 3)
            assert np.shape(result[population]["K_diag_true"]) == (20, 3)
            assert isinstance(result[population]["fallbacks"], int)
        for key in ("T", "T_true", "p"):
            assert len(result[key]) == 3
