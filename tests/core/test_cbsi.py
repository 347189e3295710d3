import numpy as np
import pytest

from sma_nodes.core.dynamics.statespace import (
    DiscreteModel,
    ModalModel,
    modal_form,
    sampled_structure,
)
from sma_nodes.core.dynamics.structure import Structure, chain_structure
from sma_nodes.core.identification.cbsi import cbsi
from sma_nodes.core.identification.era import era
from sma_nodes.core.support.errors import IdentificationError

from .known_systems import random_chain


def _displacement_model(structure, dt):
    sampled = sampled_structure(structure, dt)
    n = structure.dofs
    return DiscreteModel(sampled.A, sampled.B, sampled.C[:n], sampled.D[:n], dt)


def _identify_exactly(structure, dt=0.1):
    """Exact Markov parameters -> ERA at the minimal order -> CBSI."""
    model = _displacement_model(structure, dt)
    order = 2 * structure.dofs
    models, _ = era(model.markov(81), (order,), rows=40, cols=40, dt=dt)
    return cbsi(modal_form(models[order]))


def _relative(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("dofs", [2, 3, 4, 5, 6])
def test_cbsi_recovers_random_chains(dofs):
    rng = np.random.default_rng(100 + dofs)
    structure = random_chain(rng, dofs)
    identified = _identify_exactly(structure)
    for name in ("M", "D", "K"):
        assert _relative(getattr(identified, name), getattr(structure, name)) < 1e-6, name
    assert identified.velocity_feedthrough < 1e-6


def test_cbsi_handles_non_proportional_damping():
    base = chain_structure([1.0, 1.5, 0.8], [10.0, 8.0, 12.0])
    D = np.array([[0.8, -0.1, 0.0], [-0.1, 0.05, 0.0], [0.0, 0.0, 0.3]])
    structure = Structure(base.M, D, base.K, base.B)
    identified = _identify_exactly(structure)
    assert _relative(identified.D, D) < 1e-6
    assert _relative(identified.K, structure.K) < 1e-6


def test_cbsi_handles_overdamped_real_modes():
    structure = chain_structure([1.0, 1.0], [10.0, 10.0], damping_alpha=3.0, damping_beta=1.5)
    eigenvalues = modal_form(_displacement_model(structure, 0.1)).eigenvalues
    assert np.sum(np.abs(eigenvalues.imag) < 1e-12) >= 2, "the test structure must have real modes"
    identified = _identify_exactly(structure)
    for name in ("M", "D", "K"):
        assert _relative(getattr(identified, name), getattr(structure, name)) < 1e-6, name


def test_cbsi_needs_as_many_displacement_outputs_as_dofs(paper_structure):
    modal = modal_form(_displacement_model(paper_structure, 0.2))
    partial = ModalModel(modal.eigenvalues, modal.input_shapes, modal.output_shapes[:2], modal.dt)
    with pytest.raises(
        IdentificationError, match="as many independent displacement outputs as DOF"
    ):
        cbsi(partial)


def test_a_negative_real_discrete_pole_has_no_continuous_equivalent():
    modal = ModalModel(
        np.array([-0.5, 0.9]), np.eye(2, dtype=complex), np.eye(1, 2, dtype=complex), 0.2
    )
    with pytest.raises(IdentificationError, match="no ZOH continuous equivalent"):
        cbsi(modal)
