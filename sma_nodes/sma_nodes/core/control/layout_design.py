"""Structural matrix assignment for any sensor and actuator layout (the paper's Eqs. 16-18).

With ``r`` actuators and a layout's channels, ``K-bar = K + B F1 Hd1``,
``D-bar = D + B F2 Hv2`` and ``M-bar = M + B F3 Ha3`` (the accelerometers through the
feedthrough-compensated loop of :mod:`.layout_loops`) reach only the actuated rows and
the sensed columns: a symmetric effective matrix is assignable only on the
*collocated* block, the DOFs that carry both an actuator and a sensor of the kind
(``p (p + 1) / 2`` entries). The rest of the structure is not assigned, but the
sampled loop moves it anyway (the hold couples every DOF): the spillover.

The design is exact for the sampled-data loop, like :func:`design_gain`: the
``p x p`` gains of each collocated block (as :func:`design_gain`'s full ``F1`` on
today's layout) are solved so that the loop's effective matrices, identified
exactly (ZOH-equivalent continuous model, then CBSI), equal the target on every
entry of the block: with ``1 < r < N`` the sampled loop is not exactly a symmetric
second-order system, and a symmetric gain would leave ``K13`` and ``K31`` apart.
Today's layout keeps :func:`design_gain`.

A symmetric matrix ``X-bar`` equal to a positive-definite ``X`` outside the
assigned block ``P`` is positive definite if and only if its Schur complement
is: ``X-bar_PP - X_Pc X_cc^-1 X_cP`` positive definite (``c`` the other DOFs).
That is the bound a target must keep; the sampled loop's spillover then shifts
the other entries slightly, so the loop itself is checked too.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import root

from ..dynamics.controller import LAYOUT_LOOPS, compensated_gain
from ..dynamics.layout import Layout, output_equation
from ..dynamics.statespace import sampled_structure
from ..dynamics.structure import Structure
from ..identification.cbsi import SecondOrderModel
from ..support.errors import DesignError, SmaError
from .design import design_gain, verified_loop
from .layout_loops import compensate, layout_loop, loop_structure, spectral_radius

__all__ = [
    "SPILLOVER_RTOL",
    "AssignableBlock",
    "assignable_block",
    "assignable_statement",
    "loop_assigns",
    "MovedEntry",
    "Spillover",
    "spillover",
    "LayoutDesign",
    "design_layout_gain",
]

#: On today's layout each loop is one of :func:`design_gain`'s modes.
_TODAYS_MODE = {
    "every_channel": "full_state",
    "displacement_channels": "position",
    "full_state": "full_state",
    "position": "position",
}

#: The effective matrix each sensor kind assigns (Eq. 18).
_ASSIGNED_BY = {"displacement": "K", "velocity": "D", "acceleration": "M"}
#: The channel kinds each layout loop feeds back.
_FED_BACK_KINDS = {"every_channel": tuple(_ASSIGNED_BY), "displacement_channels": ("displacement",)}
_UNITS = {"K": "N/m", "D": "N s/m", "M": "kg"}
_A_SENSOR = {
    "displacement": "a displacement",
    "velocity": "a velocity",
    "acceleration": "an acceleration",
}

#: An entry moves if it changes by more than this, relative to its matrix's largest entry.
SPILLOVER_RTOL = 1e-9


def _entry_name(matrix: str, i: int, j: int) -> str:
    return f"{matrix}{i + 1}{j + 1}"


@dataclass(frozen=True)
class AssignableBlock:
    """The entries of one effective matrix a layout can assign.

    Attributes
    ----------
    matrix : str
        ``K``, ``D`` or ``M``.
    dofs : tuple of int
        The collocated DOFs (1-based): an actuator and a sensor of the kind.
    actuator_rows : tuple of int
        Index in the input vector of each DOF's actuator.
    channel_columns : tuple of int
        Index in the sensor vector of each DOF's channel of the kind.
    """

    matrix: str
    dofs: tuple
    actuator_rows: tuple
    channel_columns: tuple

    @property
    def indices(self) -> list[int]:
        """The collocated DOFs, 0-based."""
        return [d - 1 for d in self.dofs]

    @property
    def entries(self) -> list[tuple[int, int]]:
        """The assignable upper-triangle entries ``(i, j)``, 0-based, row by row."""
        idx = self.indices
        return [(a, b) for n, a in enumerate(idx) for b in idx[n:]]

    @property
    def cells(self) -> list[tuple[int, int]]:
        """Every entry ``(i, j)`` of the block, 0-based, row by row (``p^2`` of them)."""
        return [(a, b) for a in self.indices for b in self.indices]

    def entry_names(self) -> str:
        """The assignable entries by name, e.g. ``K11, K13, K33``."""
        return ", ".join(_entry_name(self.matrix, i, j) for i, j in self.entries)

    def lower_bound(self, open_loop: np.ndarray) -> np.ndarray:
        """``X_Pc X_cc^-1 X_cP``: the assigned block minus it must stay positive definite.

        Parameters
        ----------
        open_loop : ndarray, shape (N, N)
            The open loop's ``X`` (``K``, ``D`` or ``M``), which the loop leaves outside the block.

        Returns
        -------
        ndarray, shape (p, p)
            Zero when every DOF is in the block.
        """
        inside = self.indices
        outside = [i for i in range(open_loop.shape[0]) if i not in inside]
        if not outside:
            return np.zeros((len(inside), len(inside)))
        coupling = open_loop[np.ix_(inside, outside)]
        return coupling @ np.linalg.solve(open_loop[np.ix_(outside, outside)], coupling.T)

    def gain(self, block: np.ndarray, inputs: int, outputs: int) -> np.ndarray:
        """The gain ``F`` (r, q) whose ``B F H`` is ``block`` (p, p) on the collocated DOFs.

        ``F`` is zero elsewhere: ``block[a, b]`` goes from the channel at ``dofs[b]`` to the
        actuator at ``dofs[a]``.
        """
        F = np.zeros((inputs, outputs))
        F[np.ix_(self.actuator_rows, self.channel_columns)] = block
        return F


def assignable_block(layout: Layout, kind: str) -> AssignableBlock:
    """What a layout's channels of ``kind`` (displacement, velocity, acceleration) can assign."""
    columns = {dof: i for i, (dof, k) in enumerate(layout.channels) if k == kind}
    rows = {dof: i for i, dof in enumerate(layout.actuators)}
    dofs = tuple(sorted(set(columns) & set(rows)))
    return AssignableBlock(
        _ASSIGNED_BY[kind],
        dofs,
        tuple(rows[d] for d in dofs),
        tuple(columns[d] for d in dofs),
    )


def loop_assigns(layout: Layout, loop: str) -> bool:
    """Whether a layout loop assigns anything: an actuator collocated with a sensor it feeds back."""
    return any(assignable_block(layout, kind).dofs for kind in _FED_BACK_KINDS[loop])


def assignable_statement(layout: Layout, structure: Structure) -> list[str]:
    """What the layout can assign: one line per effective matrix (``K-bar``, ``D-bar``, ``M-bar``).

    Each line gives how many of the ``N (N + 1) / 2`` symmetric entries the layout can
    assign, and the bound the assigned block must keep for a positive-definite loop
    (the Schur complement of the open loop's other entries).
    """
    total = layout.dofs * (layout.dofs + 1) // 2
    lines = []
    for kind, matrix in _ASSIGNED_BY.items():
        block = assignable_block(layout, kind)
        line = f"{matrix}-bar: {len(block.entries)} of {total} symmetric entries assignable"
        if not block.dofs:
            line += f" (no actuator collocated with {_A_SENSOR[kind]} sensor)"
        elif len(block.dofs) == 1:
            least = float(block.lower_bound(getattr(structure, matrix))[0, 0])
            line += (
                f", {block.entry_names()} > {least:.3g} {_UNITS[matrix]} "
                "for a positive-definite loop"
            )
        elif len(block.dofs) < layout.dofs:
            bound = block.lower_bound(getattr(structure, matrix))
            rows = "; ".join(" ".join(f"{value:.3g}" for value in row) for row in bound)
            line += (
                f" ({block.entry_names()}), a positive-definite loop while their block minus "
                f"[{rows}] {_UNITS[matrix]} is positive definite"
            )
        else:
            line += "; the assigned matrix must stay positive definite"
        lines.append(line)
    return lines


class MovedEntry(NamedTuple):
    """One entry of an effective matrix that the loop moves (0-based ``row``, ``column``)."""

    matrix: str
    row: int
    column: int
    open_loop: float
    closed_loop: float
    assigned: bool

    @property
    def change(self) -> float:
        return self.closed_loop - self.open_loop


@dataclass(frozen=True)
class Spillover:
    """Every entry of the effective ``M``, ``D``, ``K`` that the loop moves.

    Attributes
    ----------
    moves : tuple of MovedEntry
        The upper-triangle entries that move, and the lower-triangle ones where the
        closed loop is not symmetric; matrix by matrix (``M``, ``D``, ``K``), row by row.
    """

    moves: tuple

    def lines(self) -> list[str]:
        """One line per moved entry, the assigned ones marked."""
        return [
            f"{_entry_name(m.matrix, m.row, m.column)}: {m.open_loop:.6g} -> {m.closed_loop:.6g} "
            f"({'assigned' if m.assigned else 'spillover'}, {m.change:+.3g})"
            for m in self.moves
        ]

    def largest(self, matrix: str, assigned: bool = False) -> float:
        """Largest ``|closed - open|`` among the (un)assigned entries of ``matrix`` (0 if none)."""
        return max(
            (abs(m.change) for m in self.moves if m.matrix == matrix and m.assigned == assigned),
            default=0.0,
        )


def spillover(
    open_loop: Structure, closed_loop: SecondOrderModel, assigned: dict[str, list]
) -> Spillover:
    """The :class:`Spillover` of ``closed_loop`` against ``open_loop``.

    Parameters
    ----------
    open_loop : Structure
    closed_loop : SecondOrderModel
        The loop's effective structure.
    assigned : dict
        ``K``, ``D``, ``M`` to their assigned ``(i, j)`` entries, 0-based.
    """
    moves = []
    for name in ("M", "D", "K"):
        before, after = getattr(open_loop, name), getattr(closed_loop, name)
        tol = SPILLOVER_RTOL * np.abs(before).max()
        chosen = set(assigned.get(name, []))
        for i in range(before.shape[0]):
            for j in range(before.shape[0]):
                mirrored = j < i and abs(after[i, j] - after[j, i]) <= tol
                if mirrored or abs(after[i, j] - before[i, j]) <= tol:
                    continue
                moves.append(
                    MovedEntry(
                        name, i, j, float(before[i, j]), float(after[i, j]), (i, j) in chosen
                    )
                )
    return Spillover(tuple(moves))


@dataclass(frozen=True)
class LayoutDesign:
    """A gain designed for a layout, and what the exact sampled loop does with it.

    Attributes
    ----------
    loop : str
        One of :data:`LAYOUT_LOOPS`, or ``full_state`` / ``position`` on today's layout.
    gain : ndarray, shape (r, q)
        ``F`` on the layout's whole sensor vector; zero on the channels not fed back. Under
        the names ``full_state`` and ``position``, :func:`design_gain`'s gain on ``[z; z']``
        (or ``z``).
    targets : dict
        ``K``, ``D``, ``M`` (those assigned) to the target block on the collocated DOFs,
        as designed.
    blocks : dict
        The :class:`AssignableBlock` of each assigned matrix.
    achieved : SecondOrderModel
        The exact sampled loop's effective structure.
    spillover : Spillover
    spectral_radius : float
        Largest discrete closed-loop eigenvalue magnitude.
    choice : str
        What was designed: the target itself, or the nearest reachable one and why.
    feedthrough : ndarray, shape (q, r), or None
        The design model's ``Da``, the estimate the controller compensates with when the
        loop feeds back an accelerometer; None otherwise.
    """

    loop: str
    gain: np.ndarray
    targets: dict
    blocks: dict
    achieved: SecondOrderModel
    spillover: Spillover
    spectral_radius: float
    choice: str
    feedthrough: np.ndarray | None = None

    @property
    def controller_gain(self) -> np.ndarray:
        """The gain the controller runs: ``F``, or ``[F, -F Da_hat]`` when compensating
        (:func:`~sma_nodes.core.dynamics.controller.compensated_gain`)."""
        if self.feedthrough is None:
            return self.gain
        return compensated_gain(self.gain, self.feedthrough)

    def assignment_error(self) -> float:
        """Largest ``|achieved - target|`` on the assigned blocks, relative to the largest target
        of its matrix."""
        return _assignment_error(self.targets, self.blocks, self.achieved)


def _assignment_error(targets: dict, blocks: dict, achieved: SecondOrderModel) -> float:
    errors = []
    for name, target in targets.items():
        inside = blocks[name].indices
        got = getattr(achieved, name)[np.ix_(inside, inside)]
        errors.append(float(np.abs(got - target).max() / np.abs(target).max()))
    return max(errors)


def _reachable_target(
    block: AssignableBlock,
    target: np.ndarray,
    open_loop: np.ndarray,
    nearest: bool,
    margin: float,
) -> tuple[np.ndarray, str]:
    """The target block itself if it keeps the loop positive definite, else the nearest one.

    The nearest is the least-squares (Frobenius) nearest block whose Schur complement has
    every eigenvalue at least ``margin`` times the open loop's smallest one.

    Raises
    ------
    DesignError
        One line, if the target is unreachable and not ``nearest``.
    """
    name, names = block.matrix, block.entry_names()
    bound = block.lower_bound(open_loop)
    excess = np.linalg.eigvalsh(target - bound)
    if excess.min() > 0:
        return target, f"{name}-bar: the target itself"
    if len(block.dofs) == 1:
        why = (
            f"{name}-bar target {names} = {target[0, 0]:.4g} is unreachable: with only {names} "
            f"assignable the loop is positive definite only for {names} > {bound[0, 0]:.4g}"
        )
    else:
        why = (
            f"{name}-bar target on {names} is unreachable: it minus X_Pc X_cc^-1 X_cP has "
            f"eigenvalue {excess.min():.4g} <= 0 (the loop would not be positive definite)"
        )
    if not nearest:
        raise DesignError(why)
    inside = block.indices
    open_complement = open_loop[np.ix_(inside, inside)] - bound
    floor = margin * np.linalg.eigvalsh(open_complement).min()
    values, vectors = np.linalg.eigh(target - bound)
    chosen = bound + (vectors * np.maximum(values, floor)) @ vectors.T
    return chosen, (
        f"{why}; designed instead the least-squares nearest {names} keeping the Schur complement "
        f">= {margin:g} x the open loop's ({floor:.4g} {_UNITS[name]})"
    )


def _layout_design(
    model: Structure,
    loop: str,
    gain: np.ndarray,
    targets: dict,
    blocks: dict,
    achieved: SecondOrderModel,
    radius: float,
    choice: str,
    feedthrough: np.ndarray | None = None,
) -> LayoutDesign:
    """The :class:`LayoutDesign`, its spillover measured off the blocks' assigned cells."""
    assigned = {name: block.cells for name, block in blocks.items()}
    spill = spillover(model, achieved, assigned)
    return LayoutDesign(loop, gain, targets, blocks, achieved, spill, radius, choice, feedthrough)


def _todays_design(model: Structure, dt: float, layout: Layout, loop: str, fraction, tolerance):
    """:func:`design_gain` on today's layout, as a :class:`LayoutDesign`."""
    today = design_gain(model, dt, _TODAYS_MODE[loop], fraction, tolerance=tolerance)
    gain = today.gain
    if loop in LAYOUT_LOOPS:  # on the whole sensor vector [z; z'], as on any layout
        gain = np.hstack([gain, np.zeros((gain.shape[0], layout.outputs - gain.shape[1]))])
    blocks = {"K": assignable_block(layout, "displacement")}
    targets = {"K": today.target_K}
    if today.target_D is not None:
        blocks["D"] = assignable_block(layout, "velocity")
        targets["D"] = today.target_D
    choice = "the target itself (today's layout: every entry assignable)"
    return _layout_design(
        model, loop, gain, targets, blocks, today.achieved, today.spectral_radius, choice
    )


def design_layout_gain(
    model: Structure,
    dt: float,
    layout: Layout,
    loop: str,
    stiffness_fraction: float,
    mass_factor: float = 1.0,
    nearest: bool = False,
    margin: float = 0.2,
    tolerance: float = 1e-10,
) -> LayoutDesign:
    """Design the SMA gain of ``layout`` for the exact sampled loop.

    Parameters
    ----------
    model : Structure
        The healthy design model; its ``B`` is the layout's actuators.
    dt : float
        Sample time of the digital loop.
    layout : Layout
    loop : str
        ``every_channel`` assigns ``K-bar`` from the displacement channels, ``D-bar`` from
        the velocity channels and ``M-bar`` from the acceleration channels (through the
        feedthrough-compensated loop, :func:`compensated_loop`, with the exact ``Da``);
        ``displacement_channels`` assigns ``K-bar`` only. On today's layout they are
        :func:`design_gain`'s ``full_state`` and ``position`` (which names are accepted
        there too), gains bit for bit.
    stiffness_fraction : float
        ``gamma`` in (0, 1]: the target is ``gamma K`` and ``sqrt(gamma) D`` on the
        assignable blocks.
    mass_factor : float
        The target ``M-bar`` block is ``mass_factor M`` (1: hold the mass where the hold
        would move it), with ``every_channel`` on a layout with collocated accelerometers;
        elsewhere it must be 1.
    nearest : bool
        For an unreachable target, design the nearest reachable one (see ``margin``)
        instead of refusing; and where the sampled loop cannot reach even that exactly, the
        gain that reaches it in least squares on the assigned entries (Levenberg-Marquardt).
        :attr:`LayoutDesign.choice` says which.
    margin : float
        With ``nearest``: the Schur complement of the designed block keeps at least this
        fraction of the open loop's smallest eigenvalue of it.
    tolerance : float
        Relative residual the solver must reach.

    Returns
    -------
    LayoutDesign

    Raises
    ------
    DesignError
        One line: an unknown loop, a fraction or mass factor out of range (or a mass factor
        where no mass is assigned), a model whose ``B`` is not the layout's, nothing
        assignable, an unreachable target (unless ``nearest``), no convergence, an unstable
        or not positive-definite loop.
    """
    if not mass_factor > 0:
        raise DesignError(f"target mass factor must be positive, got {mass_factor}")
    if mass_factor != 1.0 and (
        loop != "every_channel" or not assignable_block(layout, "acceleration").dofs
    ):
        raise DesignError(
            f"a mass factor ({mass_factor:g}) needs the every_channel loop and an actuator "
            "collocated with an accelerometer"
        )
    if layout.is_every_mass and loop in _TODAYS_MODE:
        return _todays_design(model, dt, layout, loop, stiffness_fraction, tolerance)
    if loop not in LAYOUT_LOOPS:
        raise DesignError(
            f"a layout's SMA loop must be one of {', '.join(LAYOUT_LOOPS)}, got {loop!r}"
        )
    if not 0 < stiffness_fraction <= 1:
        raise DesignError(f"target stiffness fraction must be in (0, 1], got {stiffness_fraction}")
    if not np.array_equal(model.B, layout.input_matrix()):
        raise DesignError("the design model's B is not the layout's actuators")
    kinds = _FED_BACK_KINDS[loop]
    scales = {"K": stiffness_fraction, "D": np.sqrt(stiffness_fraction), "M": mass_factor}
    blocks, targets, choices = {}, {}, []
    for kind in kinds:
        block = assignable_block(layout, kind)
        if not block.dofs:
            continue
        open_loop = getattr(model, block.matrix)
        inside = block.indices
        wanted_block = scales[block.matrix] * open_loop[np.ix_(inside, inside)]
        target, choice = _reachable_target(block, wanted_block, open_loop, nearest, margin)
        blocks[block.matrix], targets[block.matrix] = block, target
        choices.append(choice)
    if not blocks:
        raise DesignError(
            f"the {loop} loop of this layout assigns nothing: no actuator is collocated with a "
            f"sensor it feeds back ({', '.join(kinds)})"
        )
    r, q = layout.inputs, layout.outputs
    feedthrough = None
    if "M" in blocks:  # state [x; u[k-1]], the accelerometers' feedthrough compensated exactly
        sensed = sampled_structure(model, dt, layout)
        feedthrough = output_equation(model, layout)[1]

        def loop_of(F):
            return compensate(sensed, feedthrough, F, 0.0)
    else:
        plant = sampled_structure(model, dt)

        def loop_of(F):
            return layout_loop(plant, F, layout)

    sizes = [len(block.dofs) for block in blocks.values()]

    def gain_of(theta):
        """``theta``: every assigned block's ``p^2`` gains, row by row, block after block."""
        F, start = np.zeros((r, q)), 0
        for block, p in zip(blocks.values(), sizes):
            F += block.gain(theta[start : start + p * p].reshape(p, p), r, q)
            start += p * p
        return F

    def block_values(matrices, name):
        """The assigned block of ``matrices.<name>`` (full N x N), row by row."""
        inside = blocks[name].indices
        return getattr(matrices, name)[np.ix_(inside, inside)].ravel()

    wanted = np.concatenate([targets[n].ravel() for n in blocks])
    # the continuous design is the starting guess: X + B F H = X-bar on the collocated block
    start = wanted - np.concatenate([block_values(model, n) for n in blocks])
    scale = np.abs(wanted).max()

    def effective(theta):
        return loop_structure(loop_of(gain_of(theta)), model.B)[0]

    def residual(theta):
        try:
            achieved = effective(theta)
        except SmaError:
            return np.full(start.size, 1e6)
        got = np.concatenate([block_values(achieved, n) for n in blocks])
        return (got - wanted) / scale

    solution = root(residual, start, method="hybr", options={"xtol": 1e-13})
    final = np.abs(residual(solution.x)).max()
    least_squares = False
    if not final <= tolerance and nearest:
        # the solver may not reach a target the open-loop bound allows (near that bound it
        # can stop in a local minimum, depending on the CPU's rounding): the nearest it
        # reaches, in least squares on the assigned entries, which may be the target itself
        solution = root(residual, start, method="lm", options={"xtol": 1e-15})
        final = np.abs(residual(solution.x)).max()
        least_squares = tolerance < final < 1.0  # 1e6: no second-order equivalent
        tolerance = max(tolerance, final) if least_squares else tolerance
    if not final <= tolerance:
        raise DesignError(
            f"the {loop} design did not converge (relative residual {final:.3g}): {solution.message}"
        )
    gain = gain_of(solution.x)
    achieved = effective(solution.x)
    radius = verified_loop(loop, spectral_radius(loop_of(gain)), lambda: achieved.K)
    if least_squares:
        choices.append(
            "the solver reaches these targets only in least squares on the assigned "
            f"entries: largest miss {_assignment_error(targets, blocks, achieved):.3g} of its "
            "matrix's largest target"
        )
    return _layout_design(
        model, loop, gain, targets, blocks, achieved, radius, "; ".join(choices), feedthrough
    )
