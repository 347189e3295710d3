"""State-space forms: continuous and ZOH-sampled plants, and modal models.

A second-order structure has the state ``x = [z; z']``. Sampling with a
zero-order hold is exact: ``Ad = exp(A dt)`` and ``Bd = int_0^dt exp(A s) ds B``.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from ..support.errors import IdentificationError
from .layout import Layout, output_equation
from .structure import Structure

__all__ = [
    "DiscreteModel",
    "ModalModel",
    "continuous_state_space",
    "zoh",
    "sampled_structure",
    "modal_form",
    "check_conditioned",
]


@dataclass(frozen=True)
class DiscreteModel:
    """``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``, sample time ``dt``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    def markov(self, count: int) -> np.ndarray:
        """Markov parameters ``[D, CB, CAB, ..., C A^(count-1) B]``, shape (count+1, q, r)."""
        out = np.empty((count + 1,) + self.D.shape)
        out[0] = self.D
        AkB = self.B
        for k in range(1, count + 1):
            out[k] = self.C @ AkB
            AkB = self.A @ AkB
        return out


def continuous_state_space(structure: Structure) -> tuple[np.ndarray, np.ndarray]:
    """First-order matrices ``(A, B)`` of a structure with state ``[z; z']``."""
    n = structure.dofs
    Minv = np.linalg.inv(structure.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ structure.K, -Minv @ structure.D]])
    B = np.vstack([np.zeros_like(structure.B), Minv @ structure.B])
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``(Ad, Bd)`` of ``(A, B)``."""
    n, r = B.shape
    block = np.zeros((n + r, n + r))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = expm(block * dt)
    return phi[:n, :n], phi[:n, n:]


def sampled_structure(
    structure: Structure, dt: float, layout: Layout | None = None
) -> DiscreteModel:
    """ZOH-sampled structure with the sensors of ``layout``.

    Parameters
    ----------
    structure : Structure
        Its ``B`` is the layout's actuators.
    dt : float
    layout : Layout, optional
        The sensors; None: the state itself, displacements and velocities ``[z; z']``.

    Returns
    -------
    DiscreteModel
        State ``[z; z']``; with accelerometers (read just before the hold update,
        ``y[k] = Ca x[k] + Da u[k-1]``) the state is ``[z; z'; u[k-1]]``, the force
        held over the past period: ``r`` poles at z = 0, and no direct feedthrough.
    """
    A, B = continuous_state_space(structure)
    Ad, Bd = zoh(A, B, dt)
    n, r = B.shape
    if layout is None:
        return DiscreteModel(A=Ad, B=Bd, C=np.eye(n), D=np.zeros((n, r)), dt=dt)
    C, feedthrough = output_equation(structure, layout)
    if not layout.has_acceleration:
        return DiscreteModel(A=Ad, B=Bd, C=C, D=np.zeros((layout.outputs, r)), dt=dt)
    held = np.block([[Ad, np.zeros((n, r))], [np.zeros((r, n + r))]])
    return DiscreteModel(
        A=held,
        B=np.vstack([Bd, np.eye(r)]),
        C=np.hstack([C, feedthrough]),
        D=np.zeros((layout.outputs, r)),
        dt=dt,
    )


@dataclass(frozen=True)
class ModalModel:
    """A discrete model in modal coordinates: ``A = diag(eigenvalues)``.

    Attributes
    ----------
    eigenvalues : ndarray, shape (n,)
        Discrete-time eigenvalues ``mu``; complex ones come in conjugate pairs.
    input_shapes : ndarray, shape (n, r)
        Modal input matrix (rows of ``Psi^-1 B``).
    output_shapes : ndarray, shape (q, n)
        Modal output matrix (columns of ``C Psi``).
    dt : float
        Sample time.
    """

    eigenvalues: np.ndarray
    input_shapes: np.ndarray
    output_shapes: np.ndarray
    dt: float

    @property
    def order(self) -> int:
        return self.eigenvalues.size

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """ZOH-equivalent continuous modes ``(s, Bc)``; the output shapes are unchanged.

        For ``mu = exp(s dt)`` the hold gives ``b_d = (mu - 1) / s * b_c``.

        Raises
        ------
        IdentificationError
            If an eigenvalue is zero or real negative: no continuous system
            sampled with a ZOH has such a pole.
        """
        mu = self.eigenvalues
        bad = (np.abs(mu.imag) <= 1e-12 * np.abs(mu)) & (mu.real <= 0)
        if np.any(bad):
            raise IdentificationError(
                f"discrete eigenvalue(s) {mu[bad].real.tolist()} are real and non-positive: "
                "the model has no ZOH continuous equivalent"
            )
        s = np.log(mu.astype(complex)) / self.dt
        near_one = np.abs(mu - 1.0) < 1e-12
        scale = np.where(near_one, 1.0 / self.dt, s / np.where(near_one, 1.0, mu - 1.0))
        return s, scale[:, None] * self.input_shapes

    def residues(self) -> np.ndarray:
        """Residue matrices ``c_i b_i^T`` of every mode, shape (n, q, r)."""
        return self.output_shapes.T[:, :, None] * self.input_shapes[:, None, :]

    def select(self, indices: ArrayLike) -> "ModalModel":
        """The model restricted to the modes ``indices``."""
        idx = np.asarray(indices, dtype=int)
        return ModalModel(
            self.eigenvalues[idx], self.input_shapes[idx], self.output_shapes[:, idx], self.dt
        )


def check_conditioned(
    matrix: np.ndarray, max_condition: float, problem: str, number: str = "condition number"
) -> None:
    """Raise IdentificationError if ``matrix`` is singular or worse conditioned than ``max_condition``.

    Parameters
    ----------
    matrix : ndarray
    max_condition : float
    problem : str
        What an ill-conditioned ``matrix`` means; the error reads ``<problem> (<number> <cond>)``.
    number : str
        What the condition number is called in the error.
    """
    cond = np.linalg.cond(matrix)
    if not np.isfinite(cond) or cond > max_condition:
        raise IdentificationError(f"{problem} ({number} {cond:.3g})")


def modal_form(model: DiscreteModel, max_condition: float = 1e10) -> ModalModel:
    """Diagonalize a discrete model.

    Raises
    ------
    IdentificationError
        If ``A`` is not finite or not diagonalizable (eigenvector matrix
        condition number above ``max_condition``): a singular or defective model.
    """
    if not np.all(np.isfinite(model.A)):
        raise IdentificationError("the model's A matrix has non-finite entries")
    mu, psi = np.linalg.eig(model.A)
    check_conditioned(
        psi, max_condition, "the model is singular or defective", "eigenvector condition number"
    )
    return ModalModel(
        eigenvalues=mu,
        input_shapes=np.linalg.solve(psi, model.B.astype(complex)),
        output_shapes=model.C @ psi,
        dt=model.dt,
    )
