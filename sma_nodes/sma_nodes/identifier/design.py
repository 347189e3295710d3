"""The gain the identifier designs from its design trials: at their rate, on their layout.

The live identifier's design service and ``sma-rig identify`` (offline, on bags) design alike.
"""

import dataclasses

from ..core.control.design import GainDesign, design_gain
from ..core.control.layout_design import LayoutDesign, design_layout_gain
from ..core.dynamics.controller import LAYOUT_LOOPS
from ..core.dynamics.layout import Layout
from ..core.dynamics.structure import Structure
from ..core.experiment.config import ControlConfig

__all__ = ["design_from_trials"]


def design_from_trials(
    model: Structure, first, mode: str, control: ControlConfig
) -> GainDesign | LayoutDesign:
    """The ``mode`` gain of the averaged design ``model``; ``first`` is the first design trial's
    :class:`~sma_msgs_py.convert.TrialInfo` (its rate and layout are the population's).

    Raises
    ------
    DesignError
        One line: an unknown mode, or a gain that cannot be designed.
    """
    dt = 1.0 / first.rate_hz
    fraction = control.target_stiffness_fraction
    if mode not in LAYOUT_LOOPS:  # today's modes; design_gain refuses any other name
        return design_gain(model, dt, mode, fraction)
    layout = Layout(first.dofs, first.channels, first.actuator_dofs)
    return design_layout_gain(
        dataclasses.replace(model, B=layout.input_matrix()),
        dt,
        layout,
        mode,
        fraction,
        mass_factor=control.target_mass_factor,
        nearest=control.nearest_target,
    )
