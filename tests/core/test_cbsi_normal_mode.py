"""The classical normal-mode CBSI against analytic truth."""

import numpy as np
import pytest

from sma_nodes.core.dynamics.statespace import DiscreteModel, modal_form, sampled_structure
from sma_nodes.core.dynamics.structure import Structure, chain_structure
from sma_nodes.core.identification.cbsi import cbsi
from sma_nodes.core.identification.era import era
from sma_nodes.core.support.errors import IdentificationError

from .known_systems import random_chain


def _modal(structure, dt=0.1):
    """Exact Markov parameters of the displacement outputs -> ERA at the minimal order."""
    sampled = sampled_structure(structure, dt)
    n = structure.dofs
    model = DiscreteModel(sampled.A, sampled.B, sampled.C[:n], sampled.D[:n], dt)
    order = 2 * n
    models, _ = era(model.markov(81), (order,), rows=40, cols=40, dt=dt)
    return modal_form(models[order])


def _relative(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("dofs", [2, 3, 4, 5])
def test_normal_mode_cbsi_is_exact_on_proportional_damping(dofs):
    rng = np.random.default_rng(200 + dofs)
    structure = random_chain(rng, dofs)  # D = alpha M + beta K
    identified = cbsi(_modal(structure), method="normal_mode")
    for name in ("M", "D", "K"):
        assert _relative(getattr(identified, name), getattr(structure, name)) < 1e-6, name
    assert identified.velocity_feedthrough < 1e-6


def test_normal_mode_cbsi_honours_input_and_sensor_matrices(paper_structure):
    B_in = np.diag([2.0, 1.0, 0.5])
    structure = Structure(paper_structure.M, paper_structure.D, paper_structure.K, B_in)
    identified = cbsi(_modal(structure), input_matrix=B_in, method="normal_mode")
    assert _relative(identified.K, structure.K) < 1e-6
    assert _relative(identified.M, structure.M) < 1e-6


def test_normal_mode_cbsi_misreads_non_proportional_damping():
    base = chain_structure([1.0, 1.5, 0.8], [10.0, 8.0, 12.0])
    D = np.array([[0.8, -0.1, 0.0], [-0.1, 0.05, 0.0], [0.0, 0.0, 0.3]])
    structure = Structure(base.M, D, base.K, base.B)
    modal = _modal(structure)
    assert _relative(cbsi(modal).K, structure.K) < 1e-6
    assert _relative(cbsi(modal, method="normal_mode").K, structure.K) > 1e-3


def test_normal_mode_cbsi_is_exact_on_overdamped_proportional_modes():
    structure = chain_structure(
        [1.0, 1.0, 1.0], [10.0, 10.0, 10.0], damping_alpha=3.0, damping_beta=1.5
    )
    modal = _modal(structure)
    assert np.sum(np.abs(modal.eigenvalues.imag) < 1e-12) >= 4, (
        "the test structure must have overdamped modes"
    )
    identified = cbsi(modal, method="normal_mode")
    for name in ("M", "D", "K"):
        assert _relative(getattr(identified, name), getattr(structure, name)) < 1e-6, name


def test_normal_mode_cbsi_rejects_poles_that_form_no_modes(paper_structure):
    modal = _modal(paper_structure)
    upper = np.flatnonzero(modal.eigenvalues.imag > 0)
    unpaired = modal.select(upper[:2])  # two complex poles of different modes, no conjugates
    with pytest.raises(IdentificationError, match="do not form them"):
        cbsi(unpaired, method="normal_mode")


def test_a_normal_mode_campaign_uses_the_normal_mode_variant():
    from sma_nodes.core.experiment.config import CampaignConfig
    from sma_nodes.core.experiment.offline_campaign import run_campaign

    config = CampaignConfig().replace(
        trial={"samples": 800, "trials": 3},
        control={"cases": ["open_loop", "position"]},
        identification={"cbsi": "normal_mode"},
    )
    document = run_campaign(config)
    for case, result in document["cases"].items():
        assert result["cbsi_variants"]["normal_mode"]["T"] == result["T"], case
        assert result["cbsi_variants"]["general"]["T"] != result["T"], case


def test_cbsi_refuses_an_unknown_method(paper_structure):
    with pytest.raises(ValueError, match="method must be one of general, normal_mode, got 'modal'"):
        cbsi(_modal(paper_structure), method="modal")
