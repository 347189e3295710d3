"""The sampled loops of a layout, and what a perfect identifier finds in them.

``u = u_c - F y`` on displacement and velocity channels closes a loop of the
structure's order ``2N`` (:func:`layout_loop`). An accelerometer reads
``Ca x + Da u``: feeding it back is an algebraic loop. The rig reads it just before
the hold update (:mod:`~sma_nodes.core.dynamics.layout`), ``a[k] = Ca x[k] + Da u[k-1]``,
and the feedthrough is compensated with an estimate ``Da_hat``
(:func:`compensated_loop`):

``u[k] = (I + F Da_hat)^-1 (u_c[k] - F (y[k] - Da_hat u[k-1]))``,

a loop of order ``2N + r`` (the held force ``u[k-1]`` is a state). With
``Da_hat = Da`` its ``r`` held-force poles are exactly at z = 0 and its structural
modes those of ``M + B F3 Ha3`` through the hold; ``Da_hat = 0`` is the naive loop,
whose extra poles sit near ``-f`` (negative real: no continuous equivalent).
"""

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.controller import FeedbackLaw, compensated_gain
from ..dynamics.layout import Layout, output_equation
from ..dynamics.statespace import DiscreteModel, modal_form, sampled_structure
from ..dynamics.structure import Structure
from ..identification.cbsi import SecondOrderModel, cbsi
from ..support.errors import DesignError

__all__ = [
    "layout_loop",
    "compensate",
    "compensated_loop",
    "spectral_radius",
    "loop_structure",
    "running_loop",
    "sensed_structure",
]


def _check_gain(layout: Layout, gain: np.ndarray) -> None:
    if gain.shape != (layout.inputs, layout.outputs):
        raise DesignError(
            f"the gain must be {layout.inputs} x {layout.outputs} (actuators x channels), "
            f"got {gain.shape[0]} x {gain.shape[1]}"
        )


def layout_loop(plant: DiscreteModel, gain: np.ndarray, layout: Layout) -> DiscreteModel:
    """The sampled loop from ``u_c`` to the displacements under ``u = u_c - F y``.

    Parameters
    ----------
    plant : DiscreteModel
        The sampled structure with the state ``[z; z']`` as its output
        (:func:`sampled_structure` without a layout).
    gain : ndarray, shape (r, q)
        ``F`` on the layout's sensor vector; it may feed back displacement and velocity
        channels only.
    layout : Layout

    Raises
    ------
    DesignError
        If ``gain`` has the wrong shape or feeds back an acceleration channel.
    """
    _check_gain(layout, gain)
    Hd, Hv, Ha = layout.influence()
    if np.any(gain @ Ha):
        raise DesignError(
            "this loop feeds back displacement and velocity channels only; an acceleration "
            "channel needs the feedthrough-compensated loop"
        )
    A = plant.A - plant.B @ gain @ np.hstack([Hd, Hv])
    dofs = layout.dofs
    return DiscreteModel(
        A=A, B=plant.B, C=plant.C[:dofs], D=np.zeros((dofs, plant.B.shape[1])), dt=plant.dt
    )


def compensate(
    plant: DiscreteModel, feedthrough: np.ndarray, gain: np.ndarray, feedthrough_error: float
) -> DiscreteModel:
    """The compensated loop of a sampled plant with accelerometers (see :func:`compensated_loop`).

    Parameters
    ----------
    plant : DiscreteModel
        :func:`sampled_structure` with the layout: state ``[x; u[k-1]]``.
    feedthrough : ndarray, shape (q, r)
        The sensors' true ``Da`` (:func:`output_equation`).
    gain : ndarray, shape (r, q)
    feedthrough_error : float
        ``e`` in ``Da_hat = (1 + e) Da``.

    Raises
    ------
    DesignError
        If ``I + F Da_hat`` is singular: the loop has no solution ``u[k]``.
    """
    r, outputs = gain.shape
    estimate = (1.0 + feedthrough_error) * feedthrough
    law = FeedbackLaw("every_channel", compensated_gain(gain, estimate), r, outputs)
    A, B = law.sensed_loop(plant.A, plant.B, plant.C)
    dofs = (plant.A.shape[0] - r) // 2
    return DiscreteModel(
        A=A, B=B, C=np.eye(dofs, plant.A.shape[0]), D=np.zeros((dofs, r)), dt=plant.dt
    )


def compensated_loop(
    structure: Structure,
    dt: float,
    layout: Layout,
    gain: np.ndarray,
    feedthrough_error: float = 0.0,
) -> DiscreteModel:
    """The sampled loop from ``u_c`` to the displacements under the compensated feedback.

    The :func:`running_loop` of the compensated gain with ``Da_hat = (1 + e) Da``, ``Da``
    the structure's own.

    Parameters
    ----------
    structure : Structure
        Its ``B`` is the layout's actuators; sampled every ``dt``.
    dt : float
    layout : Layout
        With at least one accelerometer (read before the hold update).
    gain : ndarray, shape (r, q)
        ``F`` on the layout's sensor vector (any kinds).
    feedthrough_error : float
        ``e`` in ``Da_hat = (1 + e) Da``: 0 compensates exactly, -1 is the naive loop.

    Returns
    -------
    DiscreteModel
        State ``[z; z'; u[k-1]]`` (order ``2N + r``), input ``u_c``, output ``z``.

    Raises
    ------
    DesignError
        If the layout has no accelerometer, the gain has the wrong shape, or
        ``I + F Da_hat`` is singular.
    """
    if not layout.has_acceleration:
        raise DesignError("the compensated loop needs an acceleration channel; the layout has none")
    _check_gain(layout, gain)
    estimate = (1.0 + feedthrough_error) * output_equation(structure, layout)[1]
    return running_loop(structure, dt, layout, "every_channel", compensated_gain(gain, estimate))


def spectral_radius(loop: DiscreteModel) -> float:
    """Largest discrete eigenvalue magnitude of ``loop``."""
    return float(np.max(np.abs(np.linalg.eigvals(loop.A))))


def loop_structure(
    loop: DiscreteModel,
    input_matrix: np.ndarray,
    output_dofs: np.ndarray | None = None,
    output_orders: np.ndarray | None = None,
) -> tuple[SecondOrderModel, np.ndarray]:
    """The effective ``M``, ``D``, ``K`` of a loop's ``2N`` structural modes, and the others.

    Parameters
    ----------
    loop : DiscreteModel
        Output the ``N`` displacements, or the channels ``sensing`` describes; order ``2N``,
        or ``2N + r`` for a compensated loop, whose ``r`` smallest eigenvalues (the held
        force) are left out.
    input_matrix : ndarray, shape (N, r)
        The actuators.
    output_dofs, output_orders : ndarray, optional
        As :func:`cbsi` takes them, for a loop whose outputs are not the displacements.

    Returns
    -------
    SecondOrderModel
        CBSI of the structural modes (a perfect identifier's ``M-bar``, ``D-bar``, ``K-bar``).
    ndarray
        The eigenvalues left out (none for a loop of order ``2N``).

    Raises
    ------
    IdentificationError
        If the structural modes have no second-order continuous equivalent.
    """
    modal = modal_form(loop)
    by_size = np.argsort(-np.abs(modal.eigenvalues), kind="stable")
    structural = 2 * input_matrix.shape[0]
    if by_size.size == structural:
        return cbsi(modal, input_matrix, output_dofs, output_orders), modal.eigenvalues[:0]
    kept = np.sort(by_size[:structural])
    return cbsi(modal.select(kept), input_matrix, output_dofs, output_orders), modal.eigenvalues[
        by_size[structural:]
    ]


def running_loop(
    structure: Structure,
    dt: float,
    layout: Layout,
    mode: str,
    gain: ArrayLike | None,
    sensed: bool = False,
) -> DiscreteModel:
    """The sampled loop a controller runs: ``structure`` under the gain of any loop.

    Parameters
    ----------
    structure, dt
        Sampled as :func:`sampled_structure` samples them (its ``B`` the layout's actuators).
    layout : Layout
    mode : str
        One of :data:`~sma_nodes.core.dynamics.controller.LOOPS`.
    gain : array_like or None
        As :class:`~sma_nodes.core.dynamics.controller.FeedbackLaw` takes it: a compensated
        gain brings its own feedthrough estimate (the design model's), which the true
        structure's ``Da`` need not equal.
    sensed : bool
        Output the layout's identified channels (:attr:`Layout.identified_channels`) instead
        of the displacements.

    Returns
    -------
    DiscreteModel
        Input ``u_c``; order ``2N``, or ``2N + r`` with accelerometers.
    """
    plant = sampled_structure(structure, dt, layout)
    law = FeedbackLaw(mode, gain, layout.inputs, layout.outputs)
    A, B = law.sensed_loop(plant.A, plant.B, plant.C)
    C = plant.C[list(layout.identified_channels)] if sensed else np.eye(layout.dofs, A.shape[0])
    return DiscreteModel(A=A, B=B, C=C, D=np.zeros((C.shape[0], B.shape[1])), dt=dt)


def sensed_structure(
    structure: Structure, dt: float, layout: Layout, mode: str, gain: ArrayLike | None
) -> SecondOrderModel:
    """What a perfect identifier finds in the loop through the layout's own sensors.

    With displacements it is the loop's effective structure (:func:`loop_structure`). An
    accelerometer read before the hold update sees the force of the past period, so in a
    loop that feeds the accelerometers back, the identified channels are not the derivatives
    of the displacements' modes: the structure they show differs from the displacements'
    (by more, the more the feedback force moves within a period). This is the truth an
    identifier with these sensors is measured against.

    Raises
    ------
    IdentificationError
        As :func:`loop_structure`.
    """
    loop = running_loop(structure, dt, layout, mode, gain, sensed=True)
    return loop_structure(
        loop,
        layout.input_matrix(),
        output_dofs=layout.identified_dofs(),
        output_orders=layout.identified_orders(),
    )[0]
