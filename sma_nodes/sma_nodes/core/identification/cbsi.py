"""Second-order structural identification (CBSI, after Alvin & Park 1994).

From a continuous first-order model with displacement sensors ``y = C_d z``,
the physical state ``[z; z']`` is ``S x`` with ``S = [C_d^+ C; C_d^+ C A]``,
because the velocity of a second-order structure has no direct input term.
In that basis ``A = [[0, I], [-M^-1 K, -M^-1 D]]`` and ``B = [0; M^-1 B_in]``,
so ``M``, ``D`` and ``K`` follow from the known actuator influence ``B_in``.
The transform is basis-free: it holds for complex (non-proportionally
damped) and real (overdamped) modes alike, with no normal-mode assumption.

A velocity or acceleration sensor reads a mode of pole ``s`` as ``s`` or
``s^2`` times its displacement shape (the paper's Eq. 12: the accelerometer's
feedthrough is no mode), so each output's modal row is divided by ``s^k``,
``k`` the derivative it reads, before the transform. With fewer actuators
than DOF (``r < N``), ``M^-1 B_in`` gives only ``r`` columns of ``M^-1``;
the symmetry of ``M``, ``K = M (M^-1 K)`` and ``D = M (M^-1 D)`` closes the
solve, provided every mode is excited by an actuator.

``cbsi(..., method="normal_mode")`` is the classical real-mode extraction of
the paper's era instead: it assumes proportional damping (real mode shapes), so
it is exact there and misreads non-proportional damping elsewhere.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.statespace import ModalModel, check_conditioned
from ..support.errors import IdentificationError

__all__ = ["SecondOrderModel", "cbsi", "CBSI_METHODS"]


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


def _influence_matrices(modal: ModalModel, input_matrix, output_dofs):
    """``(dofs, B_in, C_d)`` of a second-order model of ``modal``, checked."""
    order = modal.order
    q, r = modal.output_shapes.shape[0], modal.input_shapes.shape[1]
    if order % 2:
        raise IdentificationError(f"a second-order model needs an even order, got {order}")
    dofs = order // 2
    Cd = np.eye(q, dofs) if output_dofs is None else np.asarray(output_dofs, float)
    B_in = np.eye(dofs, r) if input_matrix is None else np.asarray(input_matrix, float)
    if q < dofs or Cd.shape != (q, dofs) or np.linalg.matrix_rank(Cd) < dofs:
        raise IdentificationError(
            f"CBSI needs as many independent displacement outputs as DOF ({dofs}); got {q} outputs"
        )
    if B_in.shape != (dofs, r) or np.linalg.matrix_rank(B_in) < min(dofs, r):
        raise IdentificationError(f"the input matrix must be {dofs} x {r} of full rank")
    return dofs, B_in, Cd


def _displacement_shapes(
    modal: ModalModel, output_orders
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(s, Bc, shapes)``: continuous modes, and each output's modal row divided by ``s^k``."""
    s, Bc = modal.continuous()
    shapes = modal.output_shapes
    if output_orders is not None:
        orders = np.asarray(output_orders, dtype=int)
        if orders.shape != (shapes.shape[0],):
            raise IdentificationError(
                f"output_orders must give one derivative order per output ({shapes.shape[0]}), "
                f"got shape {orders.shape}"
            )
        derived = orders > 0  # displacement rows are left exactly as they are
        shapes = shapes.astype(complex)
        shapes[derived] = shapes[derived] / s[None, :] ** orders[derived, None]
    return s, Bc, shapes


def _symmetric_bases(dofs: int) -> list:
    """The unit symmetric matrices, one per upper-triangle entry (``np.triu_indices`` order)."""
    bases = []
    for a, b in zip(*np.triu_indices(dofs)):
        E = np.zeros((dofs, dofs))
        E[a, b] = E[b, a] = 1.0
        bases.append(E)
    return bases


def _symmetry_equations(matrix: np.ndarray, bases: list) -> np.ndarray:
    """Rows of ``vech(M) -> upper(M A - A^T M)`` for ``A = matrix``, scaled to unit size."""
    upper = np.triu_indices(matrix.shape[0], 1)
    rows = np.array([(E @ matrix - matrix.T @ E)[upper] for E in bases]).T
    return rows / max(np.linalg.norm(matrix), 1e-300)


def _symmetric_mass(
    inverse_mass_input: np.ndarray, B_in: np.ndarray, stiffness: np.ndarray, damping: np.ndarray
) -> np.ndarray:
    """The symmetric ``M`` with ``M X = B_in`` and ``M Ak`` symmetric (``M Ad`` if need be).

    ``X = M^-1 B_in``, ``Ak = M^-1 K`` and ``Ad = M^-1 D`` are identified. ``M X = B_in``
    and the symmetry of ``K = M Ak`` determine ``M`` when every mode is excited (for one
    actuator they are square); the symmetry of ``D = M Ad`` is added only when they do
    not, because ``D`` is identified less precisely than ``K`` (about 2x on the paper's chain).

    Raises
    ------
    IdentificationError
        If the equations do not determine ``M`` (a mode no actuator excites).
    """
    dofs = B_in.shape[0]
    rows, cols = np.triu_indices(dofs)
    bases = _symmetric_bases(dofs)
    groups = [
        np.array([(E @ inverse_mass_input).ravel() for E in bases]).T,
        _symmetry_equations(stiffness, bases),
    ]
    targets = [B_in.ravel(), np.zeros(groups[1].shape[0])]
    for extra in (None, damping):
        if extra is not None:
            groups.append(_symmetry_equations(extra, bases))
            targets.append(np.zeros(groups[-1].shape[0]))
        system = np.vstack(groups)
        singular = np.linalg.svd(system, compute_uv=False)
        if singular[-1] > 1e-10 * singular[0]:
            entries = np.linalg.lstsq(system, np.concatenate(targets), rcond=None)[0]
            M = np.zeros((dofs, dofs))
            M[rows, cols] = entries
            M[cols, rows] = entries
            return M
    raise IdentificationError(
        "the actuators do not determine the mass matrix: a mode is not excited by any of them"
    )


#: ``identification.cbsi``: the extractions :func:`cbsi` offers.
CBSI_METHODS = ("general", "normal_mode")


def cbsi(
    modal: ModalModel,
    input_matrix: ArrayLike | None = None,
    output_dofs: ArrayLike | None = None,
    output_orders: ArrayLike | None = None,
    max_condition: float = 1e12,
    method: str = "general",
) -> SecondOrderModel:
    """Mass, damping and stiffness matrices from a discrete modal model.

    Parameters
    ----------
    modal : ModalModel
        Order 2N; converted to continuous time with the ZOH-exact relation of
        :meth:`ModalModel.continuous`.
    input_matrix : ndarray, shape (N, r), optional
        Known actuator influence ``B_in`` of full rank (identity by default);
        with ``r < N`` actuators the symmetry of M, D and K completes it.
    output_dofs : ndarray, shape (q, N), optional
        Which DOF each output reads, of full column rank (identity by default).
    output_orders : array_like of int, shape (q,), optional
        The derivative each output reads: 0 displacement, 1 velocity, 2
        acceleration (displacements by default).
    max_condition : float
        Largest condition number of the transform (or mode shapes) taken as regular.
    method : {"general", "normal_mode"}
        ``general``: the basis-free transform of the module docstring, for any damping;
        ``normal_mode``: the classical real-mode extraction, exact for proportional
        damping only (see Notes).

    Raises
    ------
    IdentificationError
        If the order is odd, fewer DOF than N are sensed, the transform or
        the mass matrix is singular, or the actuators leave a mode unexcited;
        with ``normal_mode``, if the poles do not form N modes or a mode has
        no real shape (its ``phi phi^T`` is not positive).
    ValueError
        If ``method`` is not one of :data:`CBSI_METHODS`.

    Notes
    -----
    ``normal_mode`` reads each mode, a pole pair ``(s1, s2)`` (conjugate, or two real
    poles of an overdamped mode paired by their opposite residues), as one real
    normal mode ``q'' + 2 zeta w q' + w^2 q = phi^T B_in u`` with
    ``w^2 = s1 s2`` and ``2 zeta w = -(s1 + s2)``. With proportional damping
    the displacement residues are ``R1 = -R2`` and
    ``phi phi^T B_in = (R1 - R2)(s1 - s2) / 2``, which gives the
    mass-normalized shape ``phi``; the part ``R1 + R2`` that non-proportional
    damping adds is dropped. Then ``M = (Phi Phi^T)^-1``,
    ``K = Phi^-T diag(w^2) Phi^-1`` and ``D = Phi^-T diag(2 zeta w) Phi^-1``:
    exact for proportional damping, a misreading of any other. With fewer
    actuators than DOF, ``phi phi^T B_in`` is ``N x r`` of rank one: ``phi``
    is its left singular vector, scaled so that ``phi phi^T B_in`` fits it
    (a collocated actuator makes ``phi^T B_in`` non-zero).
    """
    if method not in CBSI_METHODS:
        raise ValueError(f"method must be one of {', '.join(CBSI_METHODS)}, got {method!r}")
    dofs, B_in, Cd = _influence_matrices(modal, input_matrix, output_dofs)
    s, Bc, displacement_shapes = _displacement_shapes(modal, output_orders)
    extract = _general_extraction if method == "general" else _normal_mode_extraction
    return extract(dofs, B_in, Cd, s, Bc, displacement_shapes, max_condition)


def _general_extraction(dofs, B_in, Cd, s, Bc, displacement_shapes, max_condition):
    """``method="general"`` of :func:`cbsi`: the transform to ``[z; z']``."""
    shapes = np.linalg.pinv(Cd) @ displacement_shapes
    S = np.vstack([shapes, shapes * s])
    check_conditioned(S, max_condition, "the modal-to-physical transform is singular")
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
    if B_in.shape[1] >= dofs:
        Minv = B_phys[dofs:] @ np.linalg.pinv(B_in)
        if np.linalg.cond(Minv) > max_condition:
            raise IdentificationError("the identified inverse mass matrix is singular")
        M = np.linalg.inv(Minv)
    else:
        M = _symmetric_mass(B_phys[dofs:], B_in, -A_phys[dofs:, :dofs], -A_phys[dofs:, dofs:])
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


def _normal_shape(shape_input: np.ndarray, B_in: np.ndarray) -> tuple[float, np.ndarray]:
    """``(|phi|^2, phi / |phi|)`` of one mode from ``shape_input = phi phi^T B_in``."""
    if B_in.shape[1] >= B_in.shape[0]:
        outer = shape_input @ np.linalg.pinv(B_in)
        values, vectors = np.linalg.eigh(0.5 * (outer + outer.T))
        return values[-1], vectors[:, -1]
    direction = np.linalg.svd(shape_input)[0][:, 0]
    fitted = np.outer(direction, direction @ B_in)
    return float(np.vdot(fitted, shape_input) / np.vdot(fitted, fitted)), direction


def _normal_mode_extraction(dofs, B_in, Cd, s, Bc, displacement_shapes, max_condition):
    """``method="normal_mode"`` of :func:`cbsi` (its Notes)."""
    residues = displacement_shapes.T[:, :, None] * Bc[:, None, :]  # continuous c_i b_i^T
    pairs = _mode_pairs(s, residues)
    if len(pairs) != dofs:
        raise IdentificationError(
            f"normal-mode CBSI needs {dofs} modes (pole pairs); "
            f"the poles {np.round(s, 4).tolist()} do not form them"
        )
    to_dofs = np.linalg.pinv(Cd)
    shapes = np.empty((dofs, dofs))
    stiffness, damping = np.empty(dofs), np.empty(dofs)
    for column, (a, b) in enumerate(pairs):
        stiffness[column], damping[column] = (s[a] * s[b]).real, -(s[a] + s[b]).real
        shape_input = to_dofs @ (0.5 * (residues[a] - residues[b]) * (s[a] - s[b])).real
        size, direction = _normal_shape(shape_input, B_in)
        if not (size > 0 and stiffness[column] > 0):
            raise IdentificationError(
                f"mode {column + 1} has no real mode shape (its phi phi^T is not positive)"
            )
        shapes[:, column] = np.sqrt(size) * direction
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
