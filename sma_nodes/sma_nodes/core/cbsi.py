"""Second-order structural identification (CBSI, after Alvin & Park 1994).

From a continuous first-order model with displacement sensors ``y = C_d z``,
the physical state ``[z; z']`` is ``S x`` with ``S = [C_d^+ C; C_d^+ C A]``,
because the velocity of a second-order structure has no direct input term.
In that basis ``A = [[0, I], [-M^-1 K, -M^-1 D]]`` and ``B = [0; M^-1 B_in]``,
so ``M``, ``D`` and ``K`` follow from the known actuator influence ``B_in``.
The transform is basis-free: it holds for complex (non-proportionally
damped) and real (overdamped) modes alike, with no normal-mode assumption.
"""

from dataclasses import dataclass

import numpy as np

from .errors import IdentificationError
from .statespace import ModalModel

__all__ = ["SecondOrderModel", "cbsi"]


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


def cbsi(modal: ModalModel, input_matrix=None, displacement_matrix=None, max_condition: float = 1e12) -> SecondOrderModel:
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
    order = modal.order
    q, r = modal.output_shapes.shape[0], modal.input_shapes.shape[1]
    if order % 2:
        raise IdentificationError(f"a second-order model needs an even order, got {order}")
    dofs = order // 2
    Cd = np.eye(q, dofs) if displacement_matrix is None else np.asarray(displacement_matrix, float)
    B_in = np.eye(dofs, r) if input_matrix is None else np.asarray(input_matrix, float)
    if q < dofs or Cd.shape != (q, dofs) or np.linalg.matrix_rank(Cd) < dofs:
        raise IdentificationError(f"CBSI needs as many independent displacement outputs as DOF ({dofs}); got {q} outputs")
    if B_in.shape != (dofs, r) or np.linalg.matrix_rank(B_in) < dofs:
        raise IdentificationError(f"the input matrix must be {dofs} x {r} with full row rank")
    s, Bc = modal.continuous()
    shapes = np.linalg.pinv(Cd) @ modal.output_shapes
    S = np.vstack([shapes, shapes * s])
    cond = np.linalg.cond(S)
    if not np.isfinite(cond) or cond > max_condition:
        raise IdentificationError(f"the modal-to-physical transform is singular (condition number {cond:.3g})")
    # A_phys = S diag(s) S^-1, computed as a solve
    A_phys = np.linalg.solve(S.T, (S * s).T).T
    B_phys = S @ Bc
    imaginary = max(np.abs(A_phys.imag).max() / np.abs(A_phys).max(), np.abs(B_phys.imag).max() / np.abs(B_phys).max())
    if imaginary > 1e-6:
        raise IdentificationError("the modal model is not closed under conjugation: a complex mode lacks its pair")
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
