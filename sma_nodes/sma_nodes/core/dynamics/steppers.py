"""The loop of one trial through the plant and controller steppers, as the nodes run it."""

from dataclasses import dataclass

import numpy as np

from .controller import ControllerStepper
from .plant import PlantStepper

__all__ = ["SimulatedTrial", "run_steppers"]


@dataclass(frozen=True)
class SimulatedTrial:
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


def run_steppers(
    plant: PlantStepper, controller: ControllerStepper, samples: int
) -> SimulatedTrial:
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
    return SimulatedTrial(excitation=excitation, measured=measured, command=command)
