"""Second-order structural identification (CBSI, after Alvin & Park 1994).

From a continuous first-order model with displacement sensors ``y = C_d z``,
the physical state ``[z; z']`` is ``S x`` with ``S = [C_d^+ C; C_d^+ C A]``,
because the velocity of a second-order structure has no direct input term.
In that basis ``A = [[0, I], [-M^-1 K, -M^-1 D]]`` and ``B = [0; M^-1 B_in]``,
so ``M``, ``D`` and ``K`` follow from the known actuator influence ``B_in``.
The transform is basis-free: it holds for complex (non-proportionally
damped) and real (overdamped) modes alike, with no normal-mode assumption.

:func:`normal_mode_cbsi` is the classical real-mode extraction of the
paper's era instead: it assumes proportional damping (real mode shapes), so
it is exact there and misreads non-proportional damping elsewhere.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.statespace import ModalModel
from ..support.errors import IdentificationError

__all__ = ["SecondOrderModel", "cbsi", "normal_mode_cbsi", "CBSI_VARIANTS"]


@dataclass(frozen=True)
class SecondOrderModel:
    """Identified ``M z'' + D z' + K z = B_in u``.

    Attributes
    ----------
    M, D, K : ndarray, shape (N, N)
    velocity_feedthrough : float
        ``||C_d^+ C B|| / ||M^-1 B_in||``: zero for an exact second-order model,
        a measure of how far the identified model is from one.
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    velocity_feedthrough: float = 0.0


def _influence_matrices(modal: ModalModel, input_matrix, displacement_matrix):
    """``(dofs, B_in, C_d)`` of a second-order model of ``modal``, checked."""
    order = modal.order
    q, r = modal.output_shapes.shape[0], modal.input_shapes.shape[1]
    if order % 2:
        raise IdentificationError(f"a second-order model needs an even order, got {order}")
    dofs = order // 2
    Cd = np.eye(q, dofs) if displacement_matrix is None else np.asarray(displacement_matrix, float)
    B_in = np.eye(dofs, r) if input_matrix is None else np.asarray(input_matrix, float)
    if q < dofs or Cd.shape != (q, dofs) or np.linalg.matrix_rank(Cd) < dofs:
        raise IdentificationError(
            f"CBSI needs as many independent displacement outputs as DOF ({dofs}); got {q} outputs"
        )
    if B_in.shape != (dofs, r) or np.linalg.matrix_rank(B_in) < dofs:
        raise IdentificationError(f"the input matrix must be {dofs} x {r} with full row rank")
    return dofs, B_in, Cd


def cbsi(
    modal: ModalModel,
    input_matrix: ArrayLike | None = None,
    displacement_matrix: ArrayLike | None = None,
    max_condition: float = 1e12,
) -> SecondOrderModel:
    """Mass, damping and stiffness matrices from a discrete modal model.

    Parameters
    ----------
    modal : ModalModel
        Order 2N, outputs are displacements; converted to continuous time
        with the ZOH-exact relation of :meth:`ModalModel.continuous`.
    input_matrix : ndarray, shape (N, r), optional
        Known actuator influence ``B_in`` with full row rank (identity by default).
    displacement_matrix : ndarray, shape (q, N), optional
        Known sensor influence ``C_d`` with full column rank (identity by default).

    Raises
    ------
    IdentificationError
        If the order is odd, there are fewer displacement outputs than DOF,
        or the transform or the mass matrix is singular.
    """
    dofs, B_in, Cd = _influence_matrices(modal, input_matrix, displacement_matrix)
    s, Bc = modal.continuous()
    shapes = np.linalg.pinv(Cd) @ modal.output_shapes
    S = np.vstack([shapes, shapes * s])
    cond = np.linalg.cond(S)
    if not np.isfinite(cond) or cond > max_condition:
        raise IdentificationError(
            f"the modal-to-physical transform is singular (condition number {cond:.3g})"
        )
    # A_phys = S diag(s) S^-1, computed as a solve
    A_phys = np.linalg.solve(S.T, (S * s).T).T
    B_phys = S @ Bc
    imaginary = max(
        np.abs(A_phys.imag).max() / np.abs(A_phys).max(),
        np.abs(B_phys.imag).max() / np.abs(B_phys).max(),
    )
    if imaginary > 1e-6:
        raise IdentificationError(
            "the modal model is not closed under conjugation: a complex mode lacks its pair"
        )
    A_phys, B_phys = A_phys.real, B_phys.real
    Minv = B_phys[dofs:] @ np.linalg.pinv(B_in)
    if np.linalg.cond(Minv) > max_condition:
        raise IdentificationError("the identified inverse mass matrix is singular")
    M = np.linalg.inv(Minv)
    return SecondOrderModel(
        M=M,
        D=-M @ A_phys[dofs:, dofs:],
        K=-M @ A_phys[dofs:, :dofs],
        velocity_feedthrough=float(np.linalg.norm(B_phys[:dofs]) / np.linalg.norm(B_phys[dofs:])),
    )


def _matchings(items):
    """Every way to split ``items`` (even length) into unordered pairs."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for k, partner in enumerate(rest):
        for tail in _matchings(rest[:k] + rest[k + 1 :]):
            yield [(first, partner)] + tail


def _mode_pairs(s, residues) -> list:
    """The poles of each mode: conjugate pairs, and real poles paired by opposite residues."""
    scale = np.abs(s)
    upper = [int(i) for i in np.flatnonzero(s.imag > 1e-9 * scale)]
    pairs = [(i, int(np.argmin(np.abs(s - s[i].conjugate())))) for i in upper]
    real = [int(i) for i in np.flatnonzero(np.abs(s.imag) <= 1e-9 * scale)]
    if len(real) % 2:
        return []
    flat = residues.reshape(len(s), -1)
    unit = flat / np.maximum(np.linalg.norm(flat, axis=1, keepdims=True), 1e-300)

    def opposition(matching):  # one mode's two real poles have residues -R and R
        return sum(-np.real(np.vdot(unit[a], unit[b])) for a, b in matching)

    pairs += max(_matchings(real), key=opposition) if real else []
    used = sorted(i for pair in pairs for i in pair)
    conjugate = all(abs(s[b] - s[a].conjugate()) <= 1e-9 * scale[a] for a, b in pairs[: len(upper)])
    return pairs if conjugate and used == list(range(len(s))) else []


def normal_mode_cbsi(
    modal: ModalModel,
    input_matrix: ArrayLike | None = None,
    displacement_matrix: ArrayLike | None = None,
    max_condition: float = 1e12,
) -> SecondOrderModel:
    """Mass, damping and stiffness matrices by the classical normal-mode extraction.

    Each mode, a pole pair ``(s1, s2)`` (conjugate, or two real poles of an
    overdamped mode paired by their opposite residues), is read as one real
    normal mode ``q'' + 2 zeta w q' + w^2 q = phi^T B_in u`` with
    ``w^2 = s1 s2`` and ``2 zeta w = -(s1 + s2)``. With proportional damping
    the displacement residues are ``R1 = -R2`` and
    ``phi phi^T B_in = (R1 - R2)(s1 - s2) / 2``, which gives the
    mass-normalized shape ``phi``; the part ``R1 + R2`` that non-proportional
    damping adds is dropped. Then ``M = (Phi Phi^T)^-1``,
    ``K = Phi^-T diag(w^2) Phi^-1`` and ``D = Phi^-T diag(2 zeta w) Phi^-1``:
    exact for proportional damping, a misreading of any other.

    Parameters are those of :func:`cbsi`.

    Raises
    ------
    IdentificationError
        As :func:`cbsi`, and if the poles do not form N modes or a mode has
        no real shape (its ``phi phi^T`` is not positive).
    """
    dofs, B_in, Cd = _influence_matrices(modal, input_matrix, displacement_matrix)
    s, Bc = modal.continuous()
    residues = modal.output_shapes.T[:, :, None] * Bc[:, None, :]  # continuous c_i b_i^T
    pairs = _mode_pairs(s, residues)
    if len(pairs) != dofs:
        raise IdentificationError(
            f"normal-mode CBSI needs {dofs} modes (pole pairs); "
            f"the poles {np.round(s, 4).tolist()} do not form them"
        )
    to_dofs, from_inputs = np.linalg.pinv(Cd), np.linalg.pinv(B_in)
    shapes = np.empty((dofs, dofs))
    stiffness, damping = np.empty(dofs), np.empty(dofs)
    for column, (a, b) in enumerate(pairs):
        stiffness[column], damping[column] = (s[a] * s[b]).real, -(s[a] + s[b]).real
        outer = to_dofs @ (0.5 * (residues[a] - residues[b]) * (s[a] - s[b])).real @ from_inputs
        values, vectors = np.linalg.eigh(0.5 * (outer + outer.T))
        if not (values[-1] > 0 and stiffness[column] > 0):
            raise IdentificationError(
                f"mode {column + 1} has no real mode shape (its phi phi^T is not positive)"
            )
        shapes[:, column] = np.sqrt(values[-1]) * vectors[:, -1]
    if np.linalg.cond(shapes) > max_condition:
        raise IdentificationError("the identified normal mode shapes are singular")
    inverse = np.linalg.inv(shapes)
    M = inverse.T @ inverse
    dropped = sum(residues[a] + residues[b] for a, b in pairs).real  # C_d B, continuous
    return SecondOrderModel(
        M=M,
        D=inverse.T @ np.diag(damping) @ inverse,
        K=inverse.T @ np.diag(stiffness) @ inverse,
        velocity_feedthrough=float(
            np.linalg.norm(to_dofs @ dropped) / np.linalg.norm(np.linalg.inv(M) @ B_in)
        ),
    )


#: ``identification.cbsi`` -> the extraction it names.
CBSI_VARIANTS = {"general": cbsi, "normal_mode": normal_mode_cbsi}
