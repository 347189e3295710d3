"""One trial of the sampled-data loop: through the same steppers as the nodes, or as one block.

:func:`simulate_trial` runs either path; :func:`run_trial` is the steppers'
loop, :func:`~sma_nodes.core.block.run_trial_block` the block.
"""

from dataclasses import dataclass

import numpy as np

from .controller import ControllerStepper
from .errors import ConfigError
from .plant import PlantStepper

__all__ = ["TrialRecord", "run_trial", "simulate_trial", "SIMULATIONS", "DEFAULT_SIMULATION"]

#: ``block``: :func:`~sma_nodes.core.block.run_trial_block`; ``stepper``: :func:`run_trial`.
SIMULATIONS = ("block", "stepper")
#: The offline campaign's simulation (the command line's, the sweep's): 15x faster or more than
#: the steppers the node graph runs, and equal to them to about 1e-11 in K.
DEFAULT_SIMULATION = "block"


@dataclass(frozen=True)
class TrialRecord:
    """What one trial produced, sample by sample.

    Attributes
    ----------
    excitation : ndarray, shape (L, r)
        ``u_c``, the known input used for identification.
    measured : ndarray, shape (L, q)
        Noisy sensor samples, the layout's channels (``[z; z']`` in today's).
    command : ndarray, shape (L, r)
        ``u = u_c - F y`` as sent to the actuators (before process noise).
    """

    excitation: np.ndarray
    measured: np.ndarray
    command: np.ndarray

    @property
    def displacements(self) -> np.ndarray:
        """The displacement channels of today's layout ``[z; z']``, the outputs it identifies."""
        return self.measured[:, : self.measured.shape[1] // 2]


def run_trial(plant: PlantStepper, controller: ControllerStepper, samples: int) -> TrialRecord:
    """Run ``samples`` samples: measure, command, hold, in that order every period."""
    r = plant.inputs
    excitation = np.empty((samples, r))
    command = np.empty((samples, r))
    measured = np.empty((samples, plant.measurement_noise_std.size))
    for k in range(samples):
        y = plant.measure()
        u_c, u = controller.command(y)
        plant.step(u)
        measured[k], excitation[k], command[k] = y, u_c, u
    return TrialRecord(excitation=excitation, measured=measured, command=command)


def simulate_trial(
    plant: PlantStepper,
    controller: ControllerStepper,
    samples: int,
    simulation: str = DEFAULT_SIMULATION,
) -> tuple[TrialRecord, str]:
    """Run a trial as a ``block`` or through the ``stepper`` (:data:`SIMULATIONS`).

    Returns
    -------
    record : TrialRecord
    simulation : str
        The path that ran (``block`` may have fallen back to ``stepper``).

    Raises
    ------
    ConfigError
        If ``simulation`` is not one of :data:`SIMULATIONS`.
    """
    if simulation == "block":
        from .block import run_trial_block  # the block path builds on this module's loop

        return run_trial_block(plant, controller, samples)
    if simulation == "stepper":
        return run_trial(plant, controller, samples), "stepper"
    raise ConfigError(
        f"unknown simulation {simulation!r}; expected one of {', '.join(SIMULATIONS)}"
    )
