"""Eigensystem realization (ERA) with the paper's robust two-order mode matching.

Noise makes the Hankel matrix full rank, so realizations of any order exist.
The structural modes are the ones that two realizations of different, higher
orders agree on; noise modes move from one order to the other. A mode counts
as matched only if it is of the same kind (real or complex), its continuous
eigenvalue is close, its input and output shapes agree by MAC, and its
residue has a similar size; matching is one-to-one.
"""

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..dynamics.statespace import DiscreteModel, ModalModel, modal_form
from ..support.errors import IdentificationError

__all__ = [
    "EraSettings",
    "EraResult",
    "block_hankel",
    "hankel_svd",
    "era",
    "match_modes",
    "robust_era",
    "ERA_METHODS",
    "RANK_TOLERANCE",
]

#: ``minimal``: keep the minimal-order realization, validated mode by mode
#: against both higher orders. ``extracted``: the paper's literal step, keep
#: the matched modes of the lower of the two higher-order realizations.
ERA_METHODS = ("minimal", "extracted")

#: Singular values below this fraction of the largest count as zero (rank).
RANK_TOLERANCE = 1e-10


@dataclass(frozen=True)
class EraSettings:
    """Sizes and tolerances of ERA and of its mode matching.

    Attributes
    ----------
    rows, cols : int
        Block rows and columns of the Hankel matrix.
    validation_orders : tuple of int
        The two higher model orders that are compared.
    method : str
        One of :data:`ERA_METHODS`.
    eigenvalue_tolerance : float
        Largest relative distance of continuous eigenvalues ``|s_a - s_b| / |s_a|``.
    mac_threshold : float
        Smallest MAC of input and of output shapes.
    residue_tolerance : float
        Largest relative difference of residue norms.
    """

    rows: int = 60
    cols: int = 60
    validation_orders: tuple = (12, 16)
    method: str = "minimal"
    eigenvalue_tolerance: float = 0.05
    mac_threshold: float = 0.9
    residue_tolerance: float = 0.2

    def __post_init__(self):
        if self.method not in ERA_METHODS:
            raise IdentificationError(
                f"unknown ERA method {self.method!r}; expected one of {', '.join(ERA_METHODS)}"
            )
        if (
            len(self.validation_orders) != 2
            or self.validation_orders[0] >= self.validation_orders[1]
        ):
            raise IdentificationError(
                f"validation_orders must be two increasing orders, got {self.validation_orders}"
            )


@dataclass(frozen=True)
class EraResult:
    """A minimum-order modal model and how it was obtained.

    Attributes
    ----------
    modal : ModalModel
        The model handed to CBSI.
    singular_values : ndarray
        Hankel singular values (for the stabilization diagram).
    quality : str
        ``validated`` (minimal model confirmed by both higher orders),
        ``extracted`` (matched modes of the higher-order model) or
        ``fallback`` (matching failed, the unconfirmed minimal model is used).
    note : str
        Why a fallback happened, empty otherwise.
    """

    modal: ModalModel
    singular_values: np.ndarray
    quality: str
    note: str = ""

    @property
    def fell_back(self) -> bool:
        return self.quality == "fallback"


def block_hankel(markov: np.ndarray, rows: int, cols: int, shift: int = 0) -> np.ndarray:
    """Block Hankel matrix with block ``(i, j) = markov[1 + shift + i + j]``."""
    q, r = markov.shape[1:]
    index = np.add.outer(np.arange(rows), np.arange(cols)) + 1 + shift
    return markov[index].transpose(0, 2, 1, 3).reshape(rows * q, cols * r)


def _realize(U, s, Vt, H1, order, feedthrough, delay, dt) -> DiscreteModel:
    q, r = feedthrough.shape
    root = np.sqrt(s[:order])
    Un = U[:, :order] / root
    Vn = Vt[:order].T / root
    A = Un.T @ H1 @ Vn
    B = (root[:, None] * Vt[:order])[:, :r]
    if delay:
        # the Hankel matrix began at C A^delay B: undo the A^delay
        B = np.linalg.solve(np.linalg.matrix_power(A, delay), B)
    C = (U[:, :order] * root)[:q]
    return DiscreteModel(A=A, B=B, C=C, D=feedthrough, dt=dt)


def hankel_svd(
    markov: np.ndarray, rows: int, cols: int, delay: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """SVD ``(U, s, Vt)`` of the Hankel matrix ``H(delay)``, and the shifted ``H(delay + 1)``.

    ``delay = 1`` starts the Hankel matrix at the second Markov parameter ``C A B``.

    Raises
    ------
    IdentificationError
        If there are too few Markov parameters for the Hankel size.
    """
    markov = np.asarray(markov, dtype=float)
    needed = rows + cols + 1 + delay
    if markov.shape[0] < needed:
        raise IdentificationError(
            f"ERA with {rows}x{cols} blocks needs {needed} Markov parameters, got {markov.shape[0]}"
        )
    U, s, Vt = np.linalg.svd(block_hankel(markov, rows, cols, shift=delay), full_matrices=False)
    return U, s, Vt, block_hankel(markov, rows, cols, shift=delay + 1)


def _realizations(markov, svd, orders, dt, delay=0) -> dict:
    U, s, Vt, H1 = svd
    biggest = max(orders)
    if biggest > s.size:
        raise IdentificationError(
            f"model order {biggest} exceeds the Hankel matrix size {U.shape[0]}x{Vt.shape[1]}"
        )
    if not s[biggest - 1] > s[0] * RANK_TOLERANCE:
        raise IdentificationError(
            f"the Hankel matrix has rank below {biggest}: singular values {s[:biggest]}"
        )
    return {n: _realize(U, s, Vt, H1, n, markov[0], delay, dt) for n in orders}


def era(
    markov: np.ndarray, orders: Iterable[int], rows: int, cols: int, dt: float, delay: int = 0
) -> tuple[dict, np.ndarray]:
    """Realizations of several orders from one Hankel SVD.

    Parameters
    ----------
    markov : ndarray, shape (count+1, q, r)
        Markov parameters, ``markov[0] = D`` (kept as the realizations' feedthrough);
        ``count >= rows + cols + delay``.
    orders : sequence of int
    rows, cols : int
    dt : float
    delay : int
        Markov parameters left out at the start of the Hankel matrix (1 for
        accelerometers read before the hold update, whose ``C B + D u[k-1]`` term
        is no mode of the structure); the realizations' ``B`` is corrected for it.

    Returns
    -------
    models : dict of int to DiscreteModel
    singular_values : ndarray

    Raises
    ------
    IdentificationError
        If there are too few Markov parameters, an order exceeds the Hankel
        size, or the Hankel matrix is rank deficient at an order.
    """
    markov = np.asarray(markov, dtype=float)
    svd = hankel_svd(markov, rows, cols, delay)
    return _realizations(markov, svd, orders, dt, delay), svd[1]


def _representatives(modal: ModalModel) -> np.ndarray:
    """Indices of real modes and of the upper member of each complex pair."""
    return np.flatnonzero(modal.eigenvalues.imag >= 0)


def _is_real(mu) -> np.ndarray:
    return np.abs(mu.imag) <= 1e-9 * np.abs(mu)


def _mac(a, b) -> np.ndarray:
    """MAC between every column of ``a`` and every column of ``b``."""
    cross = np.abs(a.conj().T @ b) ** 2
    return cross / np.outer(np.sum(np.abs(a) ** 2, 0), np.sum(np.abs(b) ** 2, 0))


def match_modes(a: ModalModel, b: ModalModel, settings: EraSettings) -> list:
    """One-to-one matches ``(i, j)`` between representative modes of ``a`` and ``b``.

    Candidates must agree in kind, continuous eigenvalue, input and output
    MAC and residue size; among them the closest eigenvalues are paired first.
    """
    ia, ib = _representatives(a), _representatives(b)
    if ia.size == 0 or ib.size == 0:
        return []
    mu_a, mu_b = a.eigenvalues[ia], b.eigenvalues[ib]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_a = np.log(mu_a.astype(complex)) / a.dt
        s_b = np.log(mu_b.astype(complex)) / b.dt
    distance = np.abs(s_a[:, None] - s_b[None, :]) / np.abs(s_a)[:, None]
    same_kind = _is_real(mu_a)[:, None] == _is_real(mu_b)[None, :]
    mac_out = _mac(a.output_shapes[:, ia], b.output_shapes[:, ib])
    mac_in = _mac(a.input_shapes[ia].T, b.input_shapes[ib].T)
    size_a = np.linalg.norm(a.residues()[ia], axis=(1, 2))
    size_b = np.linalg.norm(b.residues()[ib], axis=(1, 2))
    size_ratio = size_a[:, None] / size_b[None, :]
    ok = (
        same_kind
        & (distance <= settings.eigenvalue_tolerance)
        & (mac_out >= settings.mac_threshold)
        & (mac_in >= settings.mac_threshold)
        & (np.abs(size_ratio - 1.0) <= settings.residue_tolerance)
    )
    pairs, used_a, used_b = [], set(), set()
    for flat in np.argsort(np.where(ok, distance, np.inf), axis=None):
        i, j = np.unravel_index(flat, distance.shape)
        if not ok[i, j]:
            break
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        pairs.append((int(ia[i]), int(ib[j])))
    return pairs


def _with_conjugates(modal: ModalModel, representatives) -> np.ndarray:
    """Indices of the given representative modes together with their conjugates."""
    mu = modal.eigenvalues
    chosen = []
    for i in representatives:
        chosen.append(i)
        if not _is_real(mu[i : i + 1])[0]:
            chosen.append(int(np.argmin(np.abs(mu - np.conj(mu[i])))))
    return np.asarray(chosen, dtype=int)


def _states(modal: ModalModel, representatives) -> int:
    return sum(1 if _is_real(modal.eigenvalues[i : i + 1])[0] else 2 for i in representatives)


def robust_era(
    markov: np.ndarray,
    true_order: int,
    dt: float,
    settings: EraSettings = EraSettings(),
    delay: int = 0,
) -> EraResult:
    """Minimum-order model whose modes two higher-order realizations agree on.

    Parameters
    ----------
    markov : ndarray, shape (count+1, q, r)
    true_order : int
        The minimum order (2N for an N-DOF structure).
    dt : float
    settings : EraSettings
    delay : int
        As in :func:`era`.

    Returns
    -------
    EraResult
        Never a silent fallback: ``quality`` says what was done.
    """
    low, high = settings.validation_orders
    if low <= true_order:
        raise IdentificationError(
            f"validation orders {settings.validation_orders} must exceed the true order {true_order}"
        )
    markov = np.asarray(markov, dtype=float)
    svd = hankel_svd(markov, settings.rows, settings.cols, delay)
    singular_values = svd[1]
    minimal = modal_form(_realizations(markov, svd, (true_order,), dt, delay)[true_order])
    if singular_values[true_order] <= RANK_TOLERANCE * singular_values[0]:
        # noise-free data: the Hankel rank itself confirms the minimal order
        return EraResult(
            minimal, singular_values, "validated", "Hankel rank equals the minimal order"
        )
    models = _realizations(markov, svd, (low, high), dt, delay)
    lower, higher = modal_form(models[low]), modal_form(models[high])
    if settings.method == "minimal":
        wanted = _representatives(minimal).size
        missing = [
            order
            for order, other in ((low, lower), (high, higher))
            if len(match_modes(minimal, other, settings)) < wanted
        ]
        if not missing:
            return EraResult(minimal, singular_values, "validated")
        note = f"modes of the order-{true_order} model not all confirmed at order(s) {missing}"
        return EraResult(minimal, singular_values, "fallback", note)
    pairs = match_modes(lower, higher, settings)
    matched = [i for i, _ in pairs]
    if _states(lower, matched) >= true_order:
        # keep the matched modes with the largest residues until the minimum order is reached
        size = np.linalg.norm(lower.residues(), axis=(1, 2))
        kept, states = [], 0
        for i in sorted(matched, key=lambda i: -size[i]):
            need = 1 if _is_real(lower.eigenvalues[i : i + 1])[0] else 2
            if states + need <= true_order:
                kept.append(i)
                states += need
        if states == true_order:
            return EraResult(
                lower.select(_with_conjugates(lower, kept)), singular_values, "extracted"
            )
    note = (
        f"orders {low} and {high} share {_states(lower, matched)} matched states, need {true_order}"
    )
    return EraResult(minimal, singular_values, "fallback", note)
