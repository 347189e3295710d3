"""Exact sampled loops computed independently of the core's route (modal form, CBSI).

The plant is sampled with ``expm``; the loop's continuous equivalent is the principal
matrix logarithm, moved to the coordinates ``[z; z']``; ``M`` follows from the known
actuators as the identifier defines it (``cbsi``): ``M = (M^-1 B B^+)^-1`` with an actuator on
every DOF, else the symmetric ``M`` of ``M (M^-1 B) = B`` and the symmetry of
``K = M (M^-1 K)``, the latter rows scaled by ``1 / ||M^-1 K||``, in least squares.
"""

import numpy as np
from scipy.linalg import expm, logm

from sma_nodes.core.dynamics.structure import Structure


def sampled_plant(structure: Structure, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of the zero-order-hold plant, state ``[z; z']``."""
    n, r = structure.dofs, structure.B.shape[1]
    Minv = np.linalg.inv(structure.M)
    big = np.zeros((2 * n + r, 2 * n + r))
    big[:n, n : 2 * n] = np.eye(n)
    big[n : 2 * n, :n] = -Minv @ structure.K
    big[n : 2 * n, n : 2 * n] = -Minv @ structure.D
    big[n : 2 * n, 2 * n :] = Minv @ structure.B
    phi = expm(big * dt)
    return phi[: 2 * n, : 2 * n], phi[: 2 * n, 2 * n :]


def effective_by_logm(A: np.ndarray, B: np.ndarray, actuators: np.ndarray, dt: float):
    """``(M, D, K, residual)`` of the discrete loop ``x[k+1] = A x + B u_c``, state ``[z; z']``.

    ``residual`` is that of the least-squares solve for ``M`` (0 when it is square or direct).
    """
    n, r = actuators.shape
    Aeq = logm(A).real / dt
    Beq = np.linalg.solve(A - np.eye(2 * n), Aeq @ B)  # ZOH: B = Aeq^-1 (A - I) Beq
    C = np.eye(n, 2 * n)
    T = np.vstack([C, C @ Aeq])
    A2 = T @ Aeq @ np.linalg.inv(T)
    G = (T @ Beq)[n:]  # M^-1 B
    Ak = -A2[n:, :n]
    if r >= n:
        M = np.linalg.inv(G @ np.linalg.pinv(actuators))
        residual = 0.0
    else:
        basis = []
        for i in range(n):
            for j in range(i, n):
                E = np.zeros((n, n))
                E[i, j] = E[j, i] = 1.0
                basis.append(E)
        upper = np.triu_indices(n, 1)
        rows = [
            np.concatenate([(E @ G).ravel(), (E @ Ak - Ak.T @ E)[upper] / np.linalg.norm(Ak)])
            for E in basis
        ]
        system = np.array(rows).T
        rhs = np.concatenate([actuators.ravel(), np.zeros(upper[0].size)])
        theta = np.linalg.lstsq(system, rhs, rcond=None)[0]
        M = sum(t * E for t, E in zip(theta, basis))
        residual = float(np.linalg.norm(system @ theta - rhs))
    return M, -M @ A2[n:, n:], M @ Ak, residual


def moved_entries(model, effective: dict) -> set:
    """``(matrix, row, column)`` of every entry of ``effective`` M, D, K that differs from
    ``model``'s by more than 1e-9 of its matrix's largest entry: the upper triangle, and a lower
    entry only where the effective matrix is not symmetric there."""
    tol = {name: 1e-9 * np.abs(getattr(model, name)).max() for name in "MDK"}
    n = model.K.shape[0]
    return {
        (name, i, j)
        for name in "MDK"
        for i in range(n)
        for j in range(n)
        if abs(effective[name][i, j] - getattr(model, name)[i, j]) > tol[name]
        and (j >= i or abs(effective[name][i, j] - effective[name][j, i]) > tol[name])
    }
