import numpy as np
import pytest

from sma_nodes.core.dynamics.statespace import DiscreteModel, modal_form
from sma_nodes.core.identification.era import EraSettings, era, robust_era
from sma_nodes.core.support.errors import IdentificationError

from .known_systems import random_stable_system


def _sorted(values):
    return np.sort_complex(np.round(values, 12))


def test_era_recovers_the_eigenvalues(rng):
    system = random_stable_system(rng, states=6, inputs=3, outputs=3)
    models, singular_values = era(system.markov(80), (6,), rows=40, cols=40, dt=system.dt)
    np.testing.assert_allclose(
        _sorted(np.linalg.eigvals(models[6].A)), _sorted(np.linalg.eigvals(system.A)), atol=1e-9
    )
    assert singular_values[6] < 1e-10 * singular_values[0]


def test_era_realization_reproduces_the_markov_parameters(rng):
    system = random_stable_system(rng, states=4, inputs=2, outputs=2)
    models, _ = era(system.markov(60), (4,), rows=30, cols=30, dt=system.dt)
    np.testing.assert_allclose(models[4].markov(60), system.markov(60), atol=1e-9)


def test_robust_era_on_noise_free_data_is_validated_by_rank(rng):
    system = random_stable_system(rng, states=6, inputs=3, outputs=3)
    result = robust_era(system.markov(130), 6, system.dt)
    assert result.quality == "validated"
    np.testing.assert_allclose(
        _sorted(result.modal.eigenvalues), _sorted(np.linalg.eigvals(system.A)), atol=1e-9
    )


def test_robust_era_validates_modes_under_noise_and_flags_a_wrong_order(rng):
    system = random_stable_system(rng, states=6, inputs=3, outputs=3)
    noisy = system.markov(130) + 1e-4 * rng.standard_normal((131, 3, 3))
    assert robust_era(noisy, 6, system.dt, EraSettings(method="minimal")).quality == "validated"
    extracted = robust_era(noisy, 6, system.dt, EraSettings(method="extracted"))
    assert extracted.quality == "extracted"
    np.testing.assert_allclose(
        _sorted(extracted.modal.eigenvalues), _sorted(np.linalg.eigvals(system.A)), atol=1e-3
    )
    # a 4-state model of a 6-state system cannot be confirmed at higher orders: never a silent fallback
    wrong = robust_era(noisy, 4, system.dt, EraSettings(method="minimal"))
    assert wrong.quality == "fallback" and wrong.note


def test_era_refuses_orders_beyond_the_hankel_size(rng):
    system = random_stable_system(rng)
    with pytest.raises(IdentificationError, match="exceeds the Hankel matrix size"):
        era(system.markov(20), (40,), rows=5, cols=5, dt=0.2)


def test_era_refuses_too_few_markov_parameters(rng):
    system = random_stable_system(rng)
    with pytest.raises(IdentificationError, match="needs 121 Markov parameters"):
        era(system.markov(50), (6,), rows=60, cols=60, dt=0.2)


def test_a_defective_model_is_refused():
    jordan = DiscreteModel(
        A=np.array([[0.9, 1.0], [0.0, 0.9]]), B=np.eye(2), C=np.eye(2), D=np.zeros((2, 2)), dt=0.2
    )
    with pytest.raises(IdentificationError, match="singular or defective"):
        modal_form(jordan)
