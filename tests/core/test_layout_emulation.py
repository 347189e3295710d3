"""Emulating any layout: the sampled sensors, the two simulation paths, and per-channel noise."""

import copy

import numpy as np
import pytest

from sma_nodes.core.dynamics.layout import Layout
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.dynamics.steppers import run_steppers
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import make_controller, make_plant, noise_levels
from sma_nodes.core.support.errors import DesignError

EVERY_KIND = [
    [dof, kind] for dof in (1, 2, 3) for kind in ("displacement", "velocity", "acceleration")
]
LAYOUTS = {
    "accelerometers, one actuator at mass 3": (
        [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]],
        [3],
    ),
    "displacement, displacement, accelerometer": (
        [[1, "displacement"], [2, "displacement"], [3, "acceleration"]],
        None,
    ),
    "velocities, actuators at masses 1 and 2": (
        [[1, "velocity"], [2, "velocity"], [3, "velocity"]],
        [1, 2],
    ),
}


def _config(channels, actuators, noise=0.005, samples=2000):
    return CampaignConfig().replace(
        sensors={"channels": channels, "measurement_noise": noise, "process_noise": noise},
        actuators={"dofs": actuators},
        trial={"samples": samples},
    )


def _steppers(config, population="healthy", trial=0):
    truth, plant = make_plant(config, population, trial, *noise_levels(config, "open_loop", None))
    return truth, plant, make_controller(config, "open_loop", None, population, trial)


def test_todays_layout_samples_the_state_itself(paper_structure):
    plain = sampled_structure(paper_structure, 0.2)
    laid_out = sampled_structure(paper_structure, 0.2, Layout.every_mass(3))
    for name in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(laid_out, name), getattr(plain, name))


def test_an_accelerometer_reads_the_acceleration_just_before_the_hold_update():
    """Every kind on every mass, noise-free: a[k] = M^-1 (B u[k-1] - K z[k] - D z'[k])."""
    config = _config(EVERY_KIND, [2, 3], noise=0.0, samples=200)
    truth, plant, controller = _steppers(config)
    record = run_steppers(plant, controller, 200)
    z, velocity, acceleration = (record.measured[:, k::3] for k in range(3))
    held = np.vstack([np.zeros((1, 2)), record.command[:-1]])  # u[-1] = 0: the plant starts at rest
    expected = np.linalg.solve(
        truth.M, (held @ truth.B.T - z @ truth.K.T - velocity @ truth.D.T).T
    ).T
    scale = np.sqrt(np.mean(expected**2))
    assert np.abs(acceleration - expected).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", LAYOUTS)
def test_the_block_equals_the_steppers_on_any_layout(name):
    config = _config(*LAYOUTS[name])
    _, plant, controller = _steppers(config, "damaged", 1)
    spare_plant, spare_controller = copy.deepcopy((plant, controller))
    block, path = simulate_trial(plant, controller, config.trial.samples, "block")
    stepper = run_steppers(spare_plant, spare_controller, config.trial.samples)
    assert path == "block"
    for field in ("measured", "command", "excitation"):
        expected = getattr(stepper, field)
        rms = np.sqrt(np.mean(expected**2, axis=0))
        assert (np.abs(getattr(block, field) - expected) / rms).max() <= 1e-12, field
    np.testing.assert_allclose(plant.state, spare_plant.state, rtol=0, atol=1e-12)


def test_each_channels_noise_is_scaled_to_its_own_signal():
    """The noise std of each channel over its noise-free RMS, measured on a long trial, is the fraction."""
    channels, actuators = LAYOUTS["displacement, displacement, accelerometer"]
    noisy = _config(channels, actuators, noise=0.005)
    measurement, process = noise_levels(noisy, "open_loop", None)
    assert process.shape == (3,) and np.all(process == 0.005 * noisy.trial.excitation_std)
    quiet = _config(channels, actuators, noise=0.0, samples=40000)
    _, plant, controller = _steppers(quiet)
    signal = simulate_trial(plant, controller, 40000)[0].measured
    rms = np.sqrt(np.mean(signal**2, axis=0))
    np.testing.assert_allclose(measurement / 0.005, rms, rtol=0.05)
    assert rms[2] > 3 * rms[0]  # the accelerometer's signal is the larger one: its noise is too


def test_a_closed_loop_of_todays_layout_is_refused_on_another():
    config = _config(*LAYOUTS["accelerometers, one actuator at mass 3"])
    with pytest.raises(
        DesignError, match=r"full_state feeds back displacement and velocity on every mass"
    ):
        make_controller(config, "full_state", np.zeros((1, 6)), "healthy", 0)
