"""Observer/Kalman filter identification (OKID).

Juang, Phan, Horta & Longman: the observer ``x+ = (A + G C) x + [B + G D, -G] [u; y]``
is asymptotically stable, so its Markov parameters die out after ``p``
samples and a least-squares fit over ``p`` past inputs and outputs finds them.
The system Markov parameters ``C A^(k-1) B`` follow by recursion.
"""

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import cho_factor, cho_solve, lstsq

from ..support.errors import DataError, IdentificationError

__all__ = ["check_io", "minimum_samples", "observer_markov", "system_markov", "okid"]


def check_io(u: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validate an input/output record and return it as float arrays (L, r), (L, q).

    Raises
    ------
    DataError
        On arrays that are not 2-D, of different lengths, or with NaN/inf.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 2 or y.ndim != 2:
        raise DataError(
            f"u and y must be 2-D (samples x channels), got shapes {u.shape} and {y.shape}"
        )
    if u.shape[0] != y.shape[0]:
        raise DataError(
            f"u and y must have the same number of samples, got {u.shape[0]} and {y.shape[0]}"
        )
    for name, value in (("u", u), ("y", y)):
        bad = ~np.isfinite(value)
        if bad.any():
            first = np.argwhere(bad)[0]
            raise DataError(
                f"{name} has {int(bad.sum())} non-finite value(s), the first at sample {first[0]}, channel {first[1]}"
            )
    return u, y


def minimum_samples(order: int, inputs: int, outputs: int) -> int:
    """Fewest samples OKID accepts: twice the unknowns per output, plus the history."""
    return 2 * (inputs + order * (inputs + outputs)) + order


def observer_markov(u: ArrayLike, y: ArrayLike, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares observer Markov parameters.

    Parameters
    ----------
    u : ndarray, shape (L, r)
    y : ndarray, shape (L, q)
    order : int
        Observer order ``p`` (number of past samples).

    Returns
    -------
    D : ndarray, shape (q, r)
    Ybar : ndarray, shape (p, q, r + q)
        ``Ybar[i-1] = C Abar^(i-1) [B + G D, -G]``.

    Raises
    ------
    IdentificationError
        If there are too few samples for the unknowns, the regression is singular, or the
        record is so large (a diverged response) that it overflows.
    """
    u, y = check_io(u, y)
    L, r = u.shape
    q = y.shape[1]
    if order < 1:
        raise IdentificationError(f"observer order must be >= 1, got {order}")
    needed = minimum_samples(order, r, q)
    if L < needed:
        raise IdentificationError(
            f"{L} samples are too few for observer order {order}: the fit has {r + order * (r + q)} unknowns "
            f"per output and needs at least {needed} samples"
        )
    v = np.hstack([u, y])
    regressor = np.hstack([u[order:]] + [v[order - i : L - i] for i in range(1, order + 1)])
    with np.errstate(over="ignore"):
        gram = regressor.T @ regressor
    if not np.all(np.isfinite(gram)):
        raise IdentificationError("the record overflows the OKID regression: the response diverged")
    # Only the input columns must be persistently exciting: noise-free outputs
    # make the output columns dependent (the observer is then not unique, the
    # system Markov parameters still are).
    inputs = np.r_[np.arange(r), r + np.add.outer((r + q) * np.arange(order), np.arange(r)).ravel()]
    spectrum = np.linalg.eigvalsh(gram[np.ix_(inputs, inputs)])
    if not spectrum[0] > 1e-12 * spectrum[-1]:
        raise IdentificationError(
            f"the input is not persistently exciting for observer order {order}: the OKID regression is rank deficient"
        )
    try:
        # normal equations: several times faster than a QR of the tall regressor
        theta = cho_solve(cho_factor(gram), regressor.T @ y[order:])
        well_posed = np.linalg.cond(gram) < 1e10
    except np.linalg.LinAlgError:
        well_posed = False
    if not well_posed:
        theta = lstsq(regressor, y[order:], lapack_driver="gelsy", check_finite=False)[0]
    coeffs = theta.T  # (q, unknowns)
    D = coeffs[:, :r]
    Ybar = coeffs[:, r:].reshape(q, order, r + q).transpose(1, 0, 2)
    return D, Ybar


def system_markov(D: np.ndarray, Ybar: np.ndarray, count: int) -> np.ndarray:
    """System Markov parameters ``[D, CB, ..., C A^(count-1) B]`` from observer ones.

    ``Y_k = Ybar1_k - sum_{i=1..min(k,p)} Ybar2_i Y_{k-i}``, with
    ``Ybar1 = C Abar^(i-1) (B + G D)`` and ``Ybar2 = C Abar^(i-1) G``.
    """
    p, q, _ = Ybar.shape
    r = D.shape[1]
    Y1 = Ybar[:, :, :r]
    Y2 = -Ybar[:, :, r:]
    out = np.empty((count + 1, q, r))
    out[0] = D
    for k in range(1, count + 1):
        m = min(k, p)
        # sum_i Y2[i-1] @ out[k-i] for i = 1..m, as one contraction
        feedback = np.einsum("iqs,isr->qr", Y2[:m], out[k - m : k][::-1])
        out[k] = (Y1[k - 1] if k <= p else 0.0) - feedback
    return out


def okid(u: ArrayLike, y: ArrayLike, observer_order: int, count: int) -> np.ndarray:
    """Markov parameters ``(count+1, q, r)`` of the system that produced ``(u, y)``."""
    D, Ybar = observer_markov(u, y, observer_order)
    return system_markov(D, Ybar, count)
