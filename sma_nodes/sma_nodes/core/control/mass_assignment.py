"""Mass assignment (the paper's ``M-bar = M + B F3 Ha3``, Eqs. 16, 18) through a digital loop.

The accelerometers are fed back through the feedthrough-compensated loop of
:mod:`.layout_loops`,
``u[k] = (I + F3 Da_hat)^-1 (u_c[k] - F3 (a[k] - Da_hat u[k-1]))``: with ``Da_hat = Da``
its ``r`` held-force poles are exactly at z = 0; an error ``Da_hat = (1 + e) Da`` moves
them off zero, and ``e = -1`` is the naive loop. To first order in ``dt`` the hold delays the force by half a period,
which adds ``(dt / 2) B F3 Ha3 M^-1 K`` to the effective damping (for the paper's
chain, ``beta = 0.05`` at 5 Hz, that is ``D -> (1 + 2 f) D`` for ``M-bar = (1 + f) M``).

The analysis here takes the continuous rule (``F3`` the collocated block of
``M-bar - M``) and reports what the exact sampled loop does with it: the effective
``M``, ``D``, ``K`` of its structural modes, the spillover, the spectral radius and the
range of feedthrough errors it tolerates. :func:`design_layout_gain` designs ``F3`` (with
``F1``, ``F2``) for the exact sampled loop instead.
"""

from dataclasses import dataclass

import numpy as np

from ..dynamics.layout import Layout, output_equation
from ..dynamics.statespace import sampled_structure
from ..dynamics.structure import Structure
from ..identification.cbsi import SecondOrderModel
from ..support.errors import DesignError, SmaError
from .layout_design import AssignableBlock, Spillover, assignable_block, spillover
from .layout_loops import compensate, compensated_loop, loop_structure, spectral_radius

__all__ = [
    "FEEDTHROUGH_SEARCH",
    "feedthrough_margin",
    "MassAssignment",
    "mass_assignment",
]

#: The feedthrough errors searched for the margin: ``Da_hat = (1 + e) Da`` for ``|e| <= this``.
FEEDTHROUGH_SEARCH = 1.0


def _stability_edge(radius_at, stable: float, unstable: float, tolerance: float = 1e-4) -> float:
    """Bisect between a stable and an unstable feedthrough error to the last stable one."""
    while abs(unstable - stable) > tolerance:
        middle = 0.5 * (stable + unstable)
        if radius_at(middle) < 1.0:
            stable = middle
        else:
            unstable = middle
    return stable


def feedthrough_margin(
    structure: Structure, dt: float, layout: Layout, gain: np.ndarray, step: float = 0.01
) -> tuple[float, float]:
    """The feedthrough errors ``(low, high)`` around 0 between which the loop stays stable.

    ``e`` is scanned from 0 outwards in ``step`` up to :data:`FEEDTHROUGH_SEARCH` each way,
    and each edge bisected to 1e-4; an edge equal to ``-FEEDTHROUGH_SEARCH`` or
    ``FEEDTHROUGH_SEARCH`` means no instability was found up to there (``-1`` is the naive,
    uncompensated loop).

    Raises
    ------
    DesignError
        If the exactly compensated loop (``e = 0``) is itself unstable.
    """
    compensated_loop(structure, dt, layout, gain)  # checks the layout and the gain
    plant = sampled_structure(structure, dt, layout)
    feedthrough = output_equation(structure, layout)[1]

    def radius_at(error):
        return spectral_radius(compensate(plant, feedthrough, gain, error))

    exact = radius_at(0.0)
    if not exact < 1.0:
        raise DesignError(
            f"the compensated acceleration loop is unstable even with the exact feedthrough: "
            f"discrete spectral radius {exact:.4f} >= 1"
        )
    edges = []
    for direction in (-1.0, 1.0):
        last = 0.0
        for error in direction * np.arange(step, FEEDTHROUGH_SEARCH + step / 2, step):
            if radius_at(error) >= 1.0:
                last = _stability_edge(radius_at, last, float(error))
                break
            last = float(error)
        edges.append(last)
    return edges[0], edges[1]


@dataclass(frozen=True)
class MassAssignment:
    """What the exact sampled loop does with a continuous-rule mass gain.

    Attributes
    ----------
    block : AssignableBlock
        The collocated accelerometer block (``M``).
    gain : ndarray, shape (r, q)
        ``F3`` on the layout's sensor vector: the collocated block of ``M-bar - M``.
    target : SecondOrderModel
        ``M`` with the block ``mass_factor M_PP``; ``D`` and ``K`` those of the structure.
    feedthrough_error : float
        ``e`` of the loop analysed (``Da_hat = (1 + e) Da``).
    achieved : SecondOrderModel
        The effective structure of the loop's ``2N`` structural modes (CBSI).
    spillover : Spillover
        Every entry of ``M``, ``D``, ``K`` the loop moves, the assigned mass entries marked.
    spectral_radius : float
    held_poles : ndarray, shape (r,)
        The loop's ``r`` smallest eigenvalues, those of the held force (0 for ``e = 0``).
    margin : tuple of float
        :func:`feedthrough_margin` of the gain.
    """

    block: AssignableBlock
    gain: np.ndarray
    target: SecondOrderModel
    feedthrough_error: float
    achieved: SecondOrderModel
    spillover: Spillover
    spectral_radius: float
    held_poles: np.ndarray
    margin: tuple

    def relative_error(self, matrix: str) -> float:
        """Largest ``|achieved - target|`` of ``matrix`` (M, D or K), relative to its largest target."""
        target = getattr(self.target, matrix)
        return float(np.abs(getattr(self.achieved, matrix) - target).max() / np.abs(target).max())


def mass_assignment(
    structure: Structure,
    dt: float,
    layout: Layout,
    mass_factor: float,
    feedthrough_error: float = 0.0,
) -> MassAssignment:
    """Assign ``M-bar_PP = mass_factor M_PP`` on the collocated accelerometer block, and analyse.

    Parameters
    ----------
    structure : Structure
        The design model; its ``B`` is the layout's actuators.
    dt : float
    layout : Layout
    mass_factor : float
        ``1 + f``: above 1 adds mass, below 1 removes it.
    feedthrough_error : float
        ``e`` in ``Da_hat = (1 + e) Da`` of the loop analysed.

    Returns
    -------
    MassAssignment

    Raises
    ------
    DesignError
        One line: no actuator collocated with an accelerometer; a target that is not
        positive definite (the block minus its Schur bound); a loop unstable with the exact
        or the given feedthrough; a loop without a continuous second-order equivalent.
    """
    if not np.array_equal(structure.B, layout.input_matrix()):
        raise DesignError("the design model's B is not the layout's actuators")
    block = assignable_block(layout, "acceleration")
    if not block.dofs:
        raise DesignError(
            "mass assignment needs an actuator collocated with an accelerometer; the layout has none"
        )
    inside = block.indices
    wanted = mass_factor * structure.M[np.ix_(inside, inside)]
    excess = np.linalg.eigvalsh(wanted - block.lower_bound(structure.M)).min()
    if not excess > 0:
        raise DesignError(
            f"M-bar target {mass_factor:g} x M on {block.entry_names()} is not positive definite "
            f"with the other masses (Schur complement eigenvalue {excess:.4g} <= 0)"
        )
    target_M = structure.M.copy()
    target_M[np.ix_(inside, inside)] = wanted
    gain = block.gain(wanted - structure.M[np.ix_(inside, inside)], layout.inputs, layout.outputs)
    margin = feedthrough_margin(structure, dt, layout, gain)
    loop = compensated_loop(structure, dt, layout, gain, feedthrough_error)
    radius = spectral_radius(loop)
    if not radius < 1.0:
        raise DesignError(
            f"the compensated acceleration loop with feedthrough error {feedthrough_error:g} is "
            f"unstable: discrete spectral radius {radius:.4f} >= 1"
        )
    try:
        achieved, held_poles = loop_structure(loop, structure.B)
    except SmaError as exc:
        raise DesignError(
            f"the compensated acceleration loop has no second-order equivalent: {exc}"
        ) from exc
    return MassAssignment(
        block=block,
        gain=gain,
        target=SecondOrderModel(target_M, structure.D, structure.K),
        feedthrough_error=feedthrough_error,
        achieved=achieved,
        spillover=spillover(structure, achieved, {"M": block.cells}),
        spectral_radius=radius,
        held_poles=held_poles,
        margin=margin,
    )
