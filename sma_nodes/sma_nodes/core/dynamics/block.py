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

A feedthrough-compensated law (:class:`~.controller.FeedbackLaw` with a history gain)
feeds back its own last command too: the recursion then runs on ``[x; u[k-1]]``.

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
    model, law = plant.model, controller.law
    measurement_noise, process_noise = plant.draw_noise(samples)
    excitation = controller.excitation.draw(samples)
    loop_gain = law.sensor_gain
    if law.history_gain is None:
        closed = model.A - model.B @ loop_gain @ model.C
        drive = (excitation - measurement_noise @ loop_gain.T + process_noise) @ model.B.T
        start = plant.state
    else:
        closed, drive, start = _compensated_recursion(
            model,
            law,
            excitation,
            measurement_noise,
            process_noise,
            plant.state,
            controller.previous,
        )
    drive[0] += closed @ start
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging loop goes to the steppers
        after = linear_recursion(closed, drive)
        states = np.vstack([start[None, :], after[:-1]])
        plant_states = states[:, : model.A.shape[0]]
        measured = plant_states @ model.C.T + measurement_noise
        if law.history_gain is None:
            command = excitation - measured @ loop_gain.T
        else:
            command = after[:, model.A.shape[0] :]  # u[k] is the next sample's last command
    if not (np.all(np.isfinite(after)) and np.all(np.abs(command) <= controller.force_limit)):
        spare_plant, spare_controller = spare
        record = run_steppers(spare_plant, spare_controller, samples)
        plant.state, plant.sample = spare_plant.state, spare_plant.sample
        controller.previous = spare_controller.previous
        return record, "stepper"
    plant.state, plant.sample = after[-1, : model.A.shape[0]].copy(), plant.sample + samples
    controller.previous = command[-1].copy()
    return SimulatedTrial(excitation=excitation, measured=measured, command=command), "block"


def _compensated_recursion(
    model, law, excitation, measurement_noise, process_noise, state, previous
):
    """The loop of a compensated law as one recursion on ``[x; u[k-1]]``.

    The plant's held force includes the process noise and the controller's last command
    does not, so both are states: with ``u = S u_c - G (C x + v) - H u[k-1]``,
    ``x+ = A x + B (u + w)`` and ``u[k-1]+ = u``.
    """
    A, B, C = model.A, model.B, model.C
    G, H, S = law.sensor_gain, law.history_gain, law.excitation_gain
    closed = np.block([[A - B @ G @ C, -B @ H], [-G @ C, -H]])
    commanded = excitation @ S.T - measurement_noise @ G.T
    drive = np.hstack([(commanded + process_noise) @ B.T, commanded])
    return closed, drive, np.concatenate([state, previous])
