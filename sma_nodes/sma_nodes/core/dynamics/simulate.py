"""One trial of the sampled-data loop: through the same steppers as the nodes, or as one block.

:func:`simulate_trial` runs either path: :func:`~.steppers.run_steppers` is the steppers'
loop, :func:`~.block.run_trial_block` the block.
"""

from ..support.errors import ConfigError
from .block import run_trial_block
from .controller import ControllerStepper
from .plant import PlantStepper
from .steppers import SimulatedTrial, run_steppers

__all__ = ["simulate_trial", "SIMULATIONS", "DEFAULT_SIMULATION"]

#: ``block``: :func:`~.block.run_trial_block`; ``stepper``: :func:`~.steppers.run_steppers`.
SIMULATIONS = ("block", "stepper")
#: The offline campaign's simulation (the command line's, the sweep's): 15x faster or more than
#: the steppers the node graph runs, and equal to them to about 1e-11 in K.
DEFAULT_SIMULATION = "block"


def simulate_trial(
    plant: PlantStepper,
    controller: ControllerStepper,
    samples: int,
    simulation: str = DEFAULT_SIMULATION,
) -> tuple[SimulatedTrial, str]:
    """Run a trial as a ``block`` or through the ``stepper`` (:data:`SIMULATIONS`).

    Returns
    -------
    tuple
        ``(record, simulation)`` as :func:`~.block.run_trial_block` returns them: ``simulation``
        is the path that ran (``block`` may have fallen back to ``stepper``).

    Raises
    ------
    ConfigError
        If ``simulation`` is not one of :data:`SIMULATIONS`.
    """
    if simulation == "block":
        return run_trial_block(plant, controller, samples)
    if simulation == "stepper":
        return run_steppers(plant, controller, samples), "stepper"
    raise ConfigError(
        f"unknown simulation {simulation!r}; expected one of {', '.join(SIMULATIONS)}"
    )
