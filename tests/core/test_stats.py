import numpy as np
import pytest
from scipy import stats

from sma_nodes.core.statistics.pooled_t import pooled_t
from sma_nodes.core.support.errors import DataError


def test_pooled_t_equals_scipy(rng):
    healthy = rng.normal(10.0, 0.1, (20, 3))
    damaged = rng.normal(9.9, 0.12, (17, 3))
    result = pooled_t(healthy, damaged)
    reference = stats.ttest_ind(healthy, damaged, equal_var=True)
    np.testing.assert_allclose(result.T, reference.statistic, rtol=1e-12)
    np.testing.assert_allclose(result.p, reference.pvalue, rtol=1e-10)
    assert result.dof == 35


def test_pooled_t_follows_equations_19_and_20():
    x1, x2 = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0])
    pooled = (2 * np.var(x1, ddof=1) + 1 * np.var(x2, ddof=1)) / 3
    expected = (x1.mean() - x2.mean()) / np.sqrt(pooled * (1 / 3 + 1 / 2))
    assert pooled_t(x1, x2).T == pytest.approx(expected, rel=1e-14)


def test_identical_structures_give_zero_or_infinite_t():
    same = np.full((5, 2), 20.0)
    shifted = same.copy()
    shifted[:, 1] -= 0.1
    result = pooled_t(same, shifted + 1e-15 * np.arange(5)[:, None])
    assert result.T[0] == 0.0 and result.p[0] == 1.0
    assert result.T[1] == np.inf and result.p[1] == 0.0


@pytest.mark.parametrize(
    "a, b, message",
    [
        (np.zeros((1, 3)), np.zeros((5, 3)), "at least 2 trials"),
        (np.zeros((4, 3)), np.zeros((5, 2)), "trailing shape"),
        (np.full((4, 3), np.nan), np.zeros((5, 3)), "NaN"),
    ],
)
def test_bad_populations_are_refused(a, b, message):
    with pytest.raises(DataError, match=message):
        pooled_t(a, b)
