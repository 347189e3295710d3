"""Second-order structures: the spring-mass chain, scatter and damage.

The chain has ``N`` masses in series; spring 1 ties mass 1 to the ground and
spring ``i`` joins masses ``i-1`` and ``i``. Springs are numbered from 1, as
in the paper ("damage in spring 3").
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..support.errors import StructureError

__all__ = [
    "Structure",
    "chain_stiffness",
    "chain_structure",
    "scatter_springs",
    "damage_springs",
    "checked_truth",
]


@dataclass(frozen=True)
class Structure:
    """Mass, damping and stiffness matrices of ``M z'' + D z' + K z = B u``.

    Attributes
    ----------
    M, D, K : ndarray, shape (N, N)
        Mass, damping and stiffness matrices.
    B : ndarray, shape (N, r)
        Input influence matrix (identity for collocated unit actuators).
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray

    @property
    def dofs(self) -> int:
        """Number of degrees of freedom ``N``."""
        return self.M.shape[0]

    def __post_init__(self):
        n = self.M.shape[0] if np.ndim(self.M) == 2 else -1
        for name in ("M", "D", "K"):
            value = getattr(self, name)
            wrong = f"{name} must be a square N x N matrix, got shape {np.shape(value)}"
            _check_square(value, n, name, wrong)
        if np.ndim(self.B) != 2 or self.B.shape[0] != n:
            raise StructureError(f"B must have N={n} rows, got shape {np.shape(self.B)}")


def _check_square(value, n: int, name: str, wrong_shape: str) -> None:
    """Raise :class:`StructureError` unless ``value`` is a finite ``n x n`` matrix.

    The error says ``wrong_shape`` for another shape, ``{name} has non-finite entries``
    for a NaN or an infinity.
    """
    if np.ndim(value) != 2 or value.shape != (n, n):
        raise StructureError(wrong_shape)
    if not np.all(np.isfinite(value)):
        raise StructureError(f"{name} has non-finite entries")


def _positive_vector(values, dofs, name) -> np.ndarray:
    vector = np.broadcast_to(np.asarray(values, dtype=float), (dofs,)).copy()
    if not np.all(np.isfinite(vector)) or np.any(vector <= 0):
        raise StructureError(f"every {name} must be finite and positive, got {vector.tolist()}")
    return vector


def chain_stiffness(springs: ArrayLike) -> np.ndarray:
    """Stiffness matrix of a grounded chain from its spring constants.

    Parameters
    ----------
    springs : array_like, shape (N,)
        Spring constants; ``springs[0]`` ties mass 1 to the ground.

    Returns
    -------
    K : ndarray, shape (N, N)
        ``K[i, i] = k_i + k_{i+1}``, ``K[i, i+1] = K[i+1, i] = -k_{i+1}``.
    """
    k = np.asarray(springs, dtype=float)
    coupling = np.append(k[1:], 0.0)
    return np.diag(k + coupling) - np.diag(k[1:], 1) - np.diag(k[1:], -1)


def chain_structure(
    masses: ArrayLike,
    springs: ArrayLike,
    damping_alpha: float = 0.0,
    damping_beta: float = 0.0,
    dofs: int | None = None,
) -> Structure:
    """Grounded spring-mass chain with proportional damping ``D = alpha M + beta K``.

    Parameters
    ----------
    masses, springs : float or array_like
        Masses and spring constants; scalars are repeated ``dofs`` times.
    damping_alpha, damping_beta : float
        Proportional damping coefficients (paper: 0 and 0.05).
    dofs : int, optional
        Number of masses when ``masses`` and ``springs`` are scalars.

    Raises
    ------
    StructureError
        If a mass or spring is not finite and positive, or a coefficient negative.
    """
    if dofs is None:
        dofs = max(np.size(masses), np.size(springs))
    if dofs < 1:
        raise StructureError(f"a chain needs at least one degree of freedom, got {dofs}")
    m = _positive_vector(masses, dofs, "mass")
    k = _positive_vector(springs, dofs, "spring stiffness")
    if damping_alpha < 0 or damping_beta < 0:
        raise StructureError(
            f"damping coefficients must be >= 0, got alpha={damping_alpha}, beta={damping_beta}"
        )
    M = np.diag(m)
    K = chain_stiffness(k)
    return Structure(M=M, D=damping_alpha * M + damping_beta * K, K=K, B=np.eye(dofs))


def scatter_springs(springs: ArrayLike, std: float, rng: np.random.Generator) -> np.ndarray:
    """Draw one trial's springs: the nominal ones plus normal scatter of ``std``.

    Raises
    ------
    StructureError
        If a drawn spring is not positive (the scatter is too large).
    """
    k = np.asarray(springs, dtype=float)
    drawn = k + std * rng.standard_normal(k.shape)
    if np.any(drawn <= 0):
        raise StructureError(
            f"stiffness scatter std={std} drew a non-positive spring: {drawn.tolist()}"
        )
    return drawn


def damage_springs(springs: ArrayLike, spring: int, fraction: float) -> np.ndarray:
    """Return the springs with spring ``spring`` (1-based) weakened by ``fraction``.

    Raises
    ------
    StructureError
        If the spring number is out of range or the fraction outside [0, 1).
    """
    k = np.array(springs, dtype=float)
    if not 1 <= spring <= k.size:
        raise StructureError(f"damaged spring must be in 1..{k.size}, got {spring}")
    if not 0.0 <= fraction < 1.0:
        raise StructureError(f"damage fraction must be in [0, 1), got {fraction}")
    k[spring - 1] *= 1.0 - fraction
    return k


#: Relative tolerance of the symmetry check of a ground truth (round-off of a plant's own arithmetic).
TRUTH_SYMMETRY_RTOL = 1e-9


def checked_truth(M: ArrayLike, D: ArrayLike, K: ArrayLike, dofs: int) -> Structure:
    """A plant's ground truth as a :class:`Structure`, once it is fit to compare against.

    Parameters
    ----------
    M, D, K : array_like
        The true mass, damping and stiffness matrices a plant announced.
    dofs : int
        The degrees of freedom of the trial they belong to.

    Returns
    -------
    Structure
        ``M``, ``D``, ``K`` with ``B`` the identity (collocated actuators).

    Raises
    ------
    StructureError
        Naming the first defect: a matrix that is not ``dofs x dofs``, not
        finite, not symmetric (to :data:`TRUTH_SYMMETRY_RTOL` of its norm),
        ``M`` or ``K`` not positive definite, ``D`` not positive semi-definite.
    """
    matrices = {}
    for name, value in (("M", M), ("D", D), ("K", K)):
        a = np.asarray(value, dtype=float)
        wrong = f"true {name} has shape {a.shape}, the trial has {dofs} DOF ({dofs} x {dofs})"
        _check_square(a, dofs, f"true {name}", wrong)
        scale = np.linalg.norm(a)
        if np.linalg.norm(a - a.T) > TRUTH_SYMMETRY_RTOL * scale:
            raise StructureError(f"true {name} is not symmetric")
        lowest = np.linalg.eigvalsh(0.5 * (a + a.T)).min()
        # D may be zero (an undamped model); its round-off may dip a hair below it
        if name == "D" and lowest < -TRUTH_SYMMETRY_RTOL * scale:
            raise StructureError(
                f"true D is not positive semi-definite (lowest eigenvalue {lowest:.3g})"
            )
        if name != "D" and not lowest > 0:
            raise StructureError(
                f"true {name} is not positive definite (lowest eigenvalue {lowest:.3g})"
            )
        matrices[name] = a
    return Structure(B=np.eye(dofs), **matrices)
