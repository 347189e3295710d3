import numpy as np
import pytest

from sma_nodes.core.identification.okid import okid
from sma_nodes.core.support.errors import DataError, IdentificationError

from .known_systems import random_stable_system, simulate


def test_okid_markov_parameters_equal_true_ones(rng):
    system = random_stable_system(rng, states=6, inputs=3, outputs=3)
    u = rng.standard_normal((1500, 3))
    y = simulate(system, u)
    estimated = okid(u, y, observer_order=4, count=40)
    true = system.markov(40)
    relative = np.linalg.norm(estimated - true) / np.linalg.norm(true)
    assert relative < 1e-6


def test_okid_with_feedthrough(rng):
    system = random_stable_system(rng, states=4, inputs=2, outputs=3)
    system = type(system)(system.A, system.B, system.C, rng.standard_normal((3, 2)), system.dt)
    u = rng.standard_normal((800, 2))
    estimated = okid(u, simulate(system, u), observer_order=3, count=20)
    np.testing.assert_allclose(
        estimated, system.markov(20), atol=1e-8 * np.abs(system.markov(20)).max()
    )


@pytest.mark.parametrize(
    "u, y, message",
    [
        (np.zeros((100, 2)), np.zeros((99, 2)), "same number of samples"),
        (np.zeros(100), np.zeros((100, 2)), "2-D"),
        (np.full((100, 2), np.nan), np.zeros((100, 2)), "non-finite"),
        (np.zeros((100, 2)), np.r_[np.zeros((99, 2)), [[np.inf, 0]]], "sample 99"),
    ],
)
def test_malformed_records_are_refused(u, y, message):
    with pytest.raises(DataError, match=message):
        okid(u, y, observer_order=2, count=5)


def test_too_few_samples_for_the_observer_order(rng):
    u = rng.standard_normal((50, 3))
    with pytest.raises(IdentificationError, match="too few for observer order 10"):
        okid(u, u, observer_order=10, count=20)


def test_an_unexcited_system_is_refused():
    u = np.zeros((500, 2))
    with pytest.raises(IdentificationError, match="rank deficient"):
        okid(u, np.zeros((500, 2)), observer_order=3, count=10)


def test_a_diverged_response_is_an_identification_error(rng):
    u = rng.standard_normal((500, 2))
    y = np.outer(1.5 ** np.arange(500), [1.0, -1.0]) * 1e100  # finite, but its squares overflow
    with pytest.raises(IdentificationError, match="response diverged"):
        okid(u, y, observer_order=3, count=10)
