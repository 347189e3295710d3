"""Structural matrix assignment (SMA): sampled-data-aware output-feedback design.

The gain ``F`` of ``u = u_c - F y`` acts through a 5 Hz sample-and-hold, so
the continuous rule ``K + F1 = Kbar`` misses: the hold behaves like a delay,
adds damping and shifts the effective stiffness by several percent. The
design here solves for the ``F`` whose *sampled* closed loop, identified
exactly (ZOH-equivalent continuous model, then CBSI), has the target
stiffness (and, with full-state feedback, damping).
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import root

from ..dynamics.controller import feedback_outputs
from ..dynamics.statespace import DiscreteModel, modal_form, sampled_structure
from ..dynamics.structure import Structure
from ..identification.cbsi import SecondOrderModel, cbsi
from ..support.errors import DesignError, SmaError

__all__ = [
    "GainDesign",
    "closed_loop",
    "effective_structure",
    "check_loop",
    "verified_loop",
    "design_gain",
]


@dataclass(frozen=True)
class GainDesign:
    """A designed gain and what the design model does with it.

    Attributes
    ----------
    mode : str
        ``full_state`` or ``position``.
    gain : ndarray, shape (r, q_fb)
    target_K, target_D : ndarray
        Assigned stiffness; damping target (None for position feedback).
    achieved : SecondOrderModel
        The design model's closed loop, identified exactly.
    spectral_radius : float
        Largest discrete closed-loop eigenvalue magnitude.
    """

    mode: str
    gain: np.ndarray
    target_K: np.ndarray
    target_D: np.ndarray | None
    achieved: SecondOrderModel
    spectral_radius: float

    @property
    def controller_gain(self) -> np.ndarray:
        """The gain the controller runs (:attr:`gain`)."""
        return self.gain

    def stiffness_error(self) -> float:
        """Largest ``|K_achieved - K_target|`` relative to the largest target element."""
        return float(np.abs(self.achieved.K - self.target_K).max() / np.abs(self.target_K).max())


def closed_loop(plant: DiscreteModel, gain: np.ndarray | None, mode: str) -> DiscreteModel:
    """Sampled loop from ``u_c`` to the displacements under ``u = u_c - F y``."""
    dofs = plant.B.shape[0] // 2
    selection = feedback_outputs(mode, dofs)
    F = (
        np.zeros((plant.B.shape[1], selection.shape[0]))
        if mode == "open_loop"
        else np.asarray(gain, float)
    )
    A = plant.A - plant.B @ F @ selection @ plant.C
    C = plant.C[:dofs]
    return DiscreteModel(A=A, B=plant.B, C=C, D=np.zeros((dofs, plant.B.shape[1])), dt=plant.dt)


def effective_structure(
    loop: DiscreteModel, input_matrix: np.ndarray | None = None
) -> SecondOrderModel:
    """The effective ``M``, ``D``, ``K`` a perfect identifier finds in ``loop``.

    ``loop`` is a :func:`closed_loop`, ``input_matrix`` its actuators' ``B_in`` (identity by
    default). This is the paper's ``Kbar`` for a digital loop; for ``open_loop`` it is the
    structure itself.
    """
    return cbsi(modal_form(loop), input_matrix=input_matrix)


def check_loop(loop: DiscreteModel, mode: str, input_matrix: np.ndarray | None = None) -> float:
    """Spectral radius of ``loop``, the :func:`closed_loop` of ``mode``.

    ``input_matrix`` as in :func:`effective_structure`.

    Raises
    ------
    DesignError
        If the loop is unstable, or its effective stiffness is not positive
        definite (the structure would lose its static stiffness).
    """
    radius = float(np.max(np.abs(np.linalg.eigvals(loop.A))))
    return verified_loop(mode, radius, lambda: effective_structure(loop, input_matrix).K)


def verified_loop(
    mode: str, radius: float, stiffness: Callable[[], np.ndarray], where: str = ""
) -> float:
    """``radius``, for a loop that is stable and keeps a positive-definite effective stiffness.

    Parameters
    ----------
    mode : str
        The loop's name, for the message.
    radius : float
        Its discrete spectral radius.
    stiffness : callable
        Returns its effective ``K`` (may raise :class:`~sma_nodes.core.support.errors.SmaError`).
    where : str
        Said after "the loop is unstable" and "not positive definite", e.g.
        ``" on the nominal structure"``.

    Raises
    ------
    DesignError
        One line: unstable, without a second-order equivalent, or not positive definite.
    """
    if not radius < 1.0:
        raise DesignError(
            f"the {mode} loop is unstable{where}: discrete spectral radius {radius:.4f} >= 1"
        )
    try:
        K = stiffness()
    except SmaError as exc:
        raise DesignError(f"the {mode} loop has no second-order equivalent: {exc}") from exc
    low = float(np.min(np.linalg.eigvalsh(0.5 * (K + K.T))))
    if not low > 0:
        raise DesignError(
            f"the {mode} loop's effective stiffness is not positive definite{where} "
            f"(smallest eigenvalue {low:.4g})"
        )
    return radius


def design_gain(
    model: Structure,
    dt: float,
    mode: str,
    stiffness_fraction: float,
    damping_target: ArrayLike | None = None,
    tolerance: float = 1e-10,
) -> GainDesign:
    """Design ``F`` so that the sampled loop's effective stiffness is ``fraction * K``.

    Parameters
    ----------
    model : Structure
        The (identified, averaged) healthy design model.
    dt : float
        Sample time of the digital loop.
    mode : {'full_state', 'position'}
        ``full_state`` assigns stiffness and damping (``F = [F1, F2]``);
        ``position`` assigns stiffness only (``F2 = 0``).
    stiffness_fraction : float
        ``gamma`` in ``Kbar = gamma K``, in (0, 1].
    damping_target : ndarray, optional
        ``Dbar`` for full-state feedback. Default ``sqrt(gamma) D``, which keeps
        every modal damping ratio of a proportionally damped model: the
        closed-loop modes stay lightly damped and well identifiable.
    tolerance : float
        Relative residual the solver must reach.

    Raises
    ------
    DesignError
        For an unknown mode, a fraction out of range, a target that is not
        positive definite, no convergence, or an unstable loop.
    """
    if mode not in ("full_state", "position"):
        raise DesignError(f"SMA design needs mode 'full_state' or 'position', got {mode!r}")
    if not 0 < stiffness_fraction <= 1:
        raise DesignError(f"target stiffness fraction must be in (0, 1], got {stiffness_fraction}")
    dofs = model.dofs
    if model.B.shape != (dofs, dofs) or np.linalg.matrix_rank(model.B) < dofs:
        raise DesignError("SMA needs as many independent actuators as DOF")
    target_K = stiffness_fraction * model.K
    target_D = None
    if mode == "full_state":
        target_D = (
            np.sqrt(stiffness_fraction) * model.D
            if damping_target is None
            else np.asarray(damping_target, float)
        )
    for name, target in (("stiffness", target_K), ("damping", target_D)):
        if target is not None and np.min(np.linalg.eigvalsh(0.5 * (target + target.T))) <= 0:
            raise DesignError(f"the target {name} matrix is not positive definite")
    plant = sampled_structure(model, dt)
    Binv = np.linalg.inv(model.B)
    # the continuous design is the starting guess: K + B F1 = Kbar, D + B F2 = Dbar
    guess = [Binv @ (target_K - model.K)]
    targets = [target_K]
    if target_D is not None:  # full-state feedback
        guess.append(Binv @ (target_D - model.D))
        targets.append(target_D)
    start = np.hstack(guess)
    scale = np.abs(target_K).max()

    def residual(theta):
        F = theta.reshape(start.shape)
        try:
            achieved = effective_structure(closed_loop(plant, F, mode), model.B)
        except SmaError:
            return np.full(start.size, 1e6)
        parts = [achieved.K - target_K]
        if target_D is not None:
            parts.append(achieved.D - target_D)
        return np.concatenate([p.ravel() for p in parts]) / scale

    solution = root(residual, start.ravel(), method="hybr", options={"xtol": 1e-13})
    gain = solution.x.reshape(start.shape)
    final = np.abs(residual(solution.x)).max()
    if not final <= tolerance:
        raise DesignError(
            f"the {mode} design did not converge (relative residual {final:.3g}): {solution.message}"
        )
    loop = closed_loop(plant, gain, mode)
    radius = check_loop(loop, mode)
    achieved = effective_structure(loop, model.B)
    return GainDesign(mode, gain, target_K, target_D, achieved, radius)
