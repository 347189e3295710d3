"""Damage statistics: the pooled two-sample t statistic of Eqs. (19)-(20)."""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats as _stats

from ..support.errors import DataError

__all__ = ["TTest", "pooled_variance", "pooled_t"]

_ROUNDING = 1e-10


@dataclass(frozen=True)
class TTest:
    """Element-wise ``T`` and two-sided ``p`` for healthy against present."""

    T: np.ndarray
    p: np.ndarray
    dof: int


def pooled_variance(healthy: ArrayLike, present: ArrayLike) -> np.ndarray:
    """``S_p^2 = ((L1 - 1) S_1^2 + (L2 - 1) S_2^2) / (L1 + L2 - 2)``, element by element."""
    x1 = np.asarray(healthy, dtype=float)
    x2 = np.asarray(present, dtype=float)
    L1, L2 = x1.shape[0], x2.shape[0]
    return ((L1 - 1) * x1.var(axis=0, ddof=1) + (L2 - 1) * x2.var(axis=0, ddof=1)) / (L1 + L2 - 2)


def pooled_t(healthy: ArrayLike, present: ArrayLike) -> TTest:
    """Pooled two-sample t statistic, element by element.

    ``T = (mean_1 - mean_2) / sqrt(S_p^2 (1/L1 + 1/L2))`` with
    ``S_p^2 = ((L1 - 1) S_1^2 + (L2 - 1) S_2^2) / (L1 + L2 - 2)``; population 1
    is the healthy one, so a stiffness loss gives a positive ``T``.

    Parameters
    ----------
    healthy, present : array_like, shape (L1, ...) and (L2, ...)
        One row per trial; trailing shapes must agree.

    Returns
    -------
    TTest
        Where both populations have no spread (below ``1e-10`` of the values,
        as for trials of one fixed structure), ``T`` is ``0`` for equal means
        and ``+-inf`` otherwise, and ``p`` is 1 or 0.

    Raises
    ------
    DataError
        On fewer than two trials in a population, mismatched shapes or NaN/inf.
    """
    x1 = np.asarray(healthy, dtype=float)
    x2 = np.asarray(present, dtype=float)
    if x1.ndim < 1 or x2.ndim < 1 or x1.shape[1:] != x2.shape[1:]:
        raise DataError(
            f"populations must share their trailing shape, got {x1.shape} and {x2.shape}"
        )
    L1, L2 = x1.shape[0], x2.shape[0]
    if L1 < 2 or L2 < 2:
        raise DataError(f"each population needs at least 2 trials, got {L1} and {L2}")
    if not (np.all(np.isfinite(x1)) and np.all(np.isfinite(x2))):
        raise DataError("a population holds NaN or inf values")
    dof = L1 + L2 - 2
    difference = x1.mean(axis=0) - x2.mean(axis=0)
    scale = np.sqrt(pooled_variance(x1, x2) * (1.0 / L1 + 1.0 / L2))
    # spreads and differences at rounding level (identical structures) count as zero
    floor = _ROUNDING * np.maximum(np.abs(x1).max(axis=0), np.abs(x2).max(axis=0))
    spread = scale > floor
    with np.errstate(divide="ignore", invalid="ignore"):
        T = np.where(
            spread,
            difference / np.where(spread, scale, 1.0),
            np.where(np.abs(difference) <= floor, 0.0, np.sign(difference) * np.inf),
        )
    p = 2.0 * _stats.t.sf(np.abs(T), dof)
    return TTest(T=T, p=p, dof=dof)
