"""The gain the identifier designs from its design trials: at their rate, on their layout.

The live identifier's design service and ``sma-rig identify`` (offline, on bags) design alike,
and as the campaigns do (:func:`~sma_nodes.core.experiment.offline_campaign.design_loop`).
"""

from ..core.control.design import GainDesign
from ..core.control.layout_design import LayoutDesign
from ..core.dynamics.layout import Layout
from ..core.dynamics.structure import Structure
from ..core.experiment.config import ControlConfig
from ..core.experiment.offline_campaign import design_loop

__all__ = ["design_from_trials"]


def design_from_trials(
    model: Structure, first, mode: str, control: ControlConfig
) -> GainDesign | LayoutDesign:
    """The ``mode`` gain of the averaged design ``model``; ``first`` is the first design trial's
    :class:`~sma_msgs_py.convert.TrialInfo` (its rate and layout are the population's).

    It raises what :func:`~sma_nodes.core.experiment.offline_campaign.design_loop` raises.
    """
    layout = Layout(first.dofs, first.channels, first.actuator_dofs)
    return design_loop(model, 1.0 / first.rate_hz, layout, mode, control)
