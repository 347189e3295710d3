"""A whole trial in one block: the steppers' loop without a Python loop per sample.

:func:`run_trial_block` produces what :func:`~.steppers.run_steppers`
produces from the same steppers: it draws each seeded stream once for the
whole trial (a generator yields the same numbers in one call of shape
``(L, m)`` as in ``L`` calls of size ``m``), and runs the sampled loop as one
linear recursion. With ``G = F S`` the controller's gain on the full sensor
vector, ``y = C x + v``, ``u = u_c - G y`` and ``x+ = A x + B (u + w)`` give

    x[k+1] = (A - B G C) x[k] + B (u_c[k] - G v[k] + w[k]),

a closed loop driven by the excitation and both noise streams, from rest.

The recursion is a doubling scan (Hillis-Steele prefix): ``log2(L)`` passes
of ``h[m:] += h[:-m] @ (A_cl^m)^T``, each one BLAS matrix product over the
whole trial. Measured against the stepper on 10,000-sample trials of 2, 3
and 6 DOF in all three loops, it took 1.3-5.8 ms and matched the stepper to
4e-13 of each channel's RMS (the stepper's own rounding dominates: it forms
``A x - B G C x`` with ``|A| ~ 4.5`` for a loop near the unit circle).
``lfilter`` per mode of the closed-loop modal form was the alternative: it
took 2.5-14 ms and was off by up to 1.6e-12, because the eigenvectors of the
lightly damped closed loop are ill-conditioned, and it fails outright on a
defective (critically damped) loop; the scan needs no decomposition.

Saturation makes the loop nonlinear. A trial whose unsaturated commands stay
within the force limit is exact as a linear block; one that would clip (or
that diverges) runs through the steppers instead, and is reported as such.
"""

import copy

import numpy as np

from .controller import ControllerStepper
from .plant import PlantStepper
from .steppers import SimulatedTrial, run_steppers

__all__ = ["linear_recursion", "run_trial_block"]


def linear_recursion(A: np.ndarray, drive: np.ndarray) -> np.ndarray:
    """States ``x[1..L]`` of ``x[k+1] = A x[k] + drive[k]`` from rest, ``x[0] = 0``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    drive : ndarray, shape (L, n)

    Returns
    -------
    ndarray, shape (L, n)
        Row ``k`` is ``x[k+1] = sum_j A^(k-j) drive[j]``.
    """
    states = np.array(drive, dtype=float)
    power, span = np.array(A, dtype=float), 1
    while span < states.shape[0]:
        states[span:] += states[:-span] @ power.T
        power, span = power @ power, 2 * span
    return states


def run_trial_block(
    plant: PlantStepper, controller: ControllerStepper, samples: int
) -> tuple[SimulatedTrial, str]:
    """Run ``samples`` samples of the steppers' loop as one block.

    The steppers end as :func:`~.steppers.run_steppers` leaves them: streams drawn,
    ``plant.state`` and ``plant.sample`` advanced.

    Returns
    -------
    record : SimulatedTrial
    simulation : str
        ``block``, or ``stepper`` if the force limit would clip a command or
        the loop diverges: then the steppers ran the trial (and raise what
        they raise for a non-finite sample).
    """
    spare = copy.deepcopy((plant, controller))  # the streams as they were, for a fallback
    model = plant.model
    measurement_noise, process_noise = plant.draw_noise(samples)
    excitation = controller.excitation.draw(samples)
    loop_gain = controller.gain @ controller.selection
    closed = model.A - model.B @ loop_gain @ model.C
    drive = (excitation - measurement_noise @ loop_gain.T + process_noise) @ model.B.T
    drive[0] += closed @ plant.state
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging loop goes to the steppers
        after = linear_recursion(closed, drive)
        states = np.vstack([plant.state[None, :], after[:-1]])
        measured = states @ model.C.T + measurement_noise
        command = excitation - measured @ loop_gain.T
    if not (np.all(np.isfinite(after)) and np.all(np.abs(command) <= controller.force_limit)):
        spare_plant, spare_controller = spare
        record = run_steppers(spare_plant, spare_controller, samples)
        plant.state, plant.sample = spare_plant.state, spare_plant.sample
        return record, "stepper"
    plant.state, plant.sample = after[-1].copy(), plant.sample + samples
    return SimulatedTrial(excitation=excitation, measured=measured, command=command), "block"
