"""The block simulation against the per-sample steppers it replaces offline."""

import copy

import numpy as np
import pytest

from sma_nodes.core.control.design import design_gain
from sma_nodes.core.dynamics.block import linear_recursion, run_trial_block
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.dynamics.steppers import run_steppers
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import run_campaign, run_population_trial
from sma_nodes.core.experiment.trial_setup import (
    make_controller,
    make_plant,
    noise_levels,
    trial_structure,
)
from sma_nodes.core.support.errors import ConfigError, DataError

SAMPLES = 3000


def _config(dofs, force_limit=None):
    orders = [2 * dofs + 2, 2 * dofs + 6]
    return CampaignConfig().replace(
        structure={"dofs": dofs},
        damage={"spring": 2},
        control={"force_limit": force_limit},
        identification={"validation_orders": orders},
        trial={"samples": SAMPLES},
    )


def _gain(config, mode):
    if mode == "open_loop":
        return None
    nominal = trial_structure(config, np.full(config.structure.dofs, config.structure.stiffness))
    return design_gain(nominal, config.dt, mode, config.control.target_stiffness_fraction).gain


def _steppers(config, mode, gain, trial=0):
    _, plant = make_plant(config, "damaged", trial, *noise_levels(config, mode, gain))
    return plant, make_controller(config, mode, gain, "damaged", trial)


def _next_draws(stepper):
    """The next samples a plant stepper or excitation generator would draw, leaving it as it is."""
    spare = copy.deepcopy(stepper)
    return np.hstack(spare.draw_noise(3)) if hasattr(spare, "draw_noise") else spare.draw(3)


def _assert_same_samples(block, stepper):
    for name in ("measured", "command", "excitation"):
        expected = getattr(stepper, name)
        rms = np.sqrt(np.mean(expected**2, axis=0))
        error = np.abs(getattr(block, name) - expected) / rms
        assert error.max() <= 1e-12, (name, error.max())


@pytest.mark.parametrize("dofs", [2, 3, 4, 5, 6])
@pytest.mark.parametrize("mode", ["open_loop", "full_state", "position"])
def test_block_equals_the_steppers_with_and_without_saturation(dofs, mode):
    config = _config(dofs)
    gain = _gain(config, mode)
    plant, controller = _steppers(config, mode, gain)
    stepper = run_steppers(plant, controller, SAMPLES)
    peak = np.abs(stepper.command).max()
    # no limit, and a limit the commands never reach: both linear blocks
    for limit in (None, 1.5 * peak):
        block_plant, block_controller = _steppers(
            config.replace(control={"force_limit": limit}), mode, gain
        )
        block, simulation = run_trial_block(block_plant, block_controller, SAMPLES)
        assert simulation == "block"
        _assert_same_samples(block, stepper)
        np.testing.assert_allclose(
            block_plant.state, plant.state, rtol=0, atol=1e-12 * np.abs(plant.state).max()
        )
        assert block_plant.sample == plant.sample == SAMPLES
        # the streams advanced as far as the steppers': the next draws agree
        for mine, theirs in (
            (block_plant, plant),
            (block_controller.excitation, controller.excitation),
        ):
            np.testing.assert_array_equal(_next_draws(mine), _next_draws(theirs))


@pytest.mark.parametrize("mode", ["open_loop", "position"])
def test_a_clipping_force_limit_falls_back_to_the_steppers(mode):
    config = _config(3, force_limit=1.0)
    gain = _gain(config, mode)
    stepper = run_steppers(*_steppers(config, mode, gain), SAMPLES)
    assert np.abs(stepper.command).max() == 1.0  # the limit clips
    plant, controller = _steppers(config, mode, gain)
    block, simulation = run_trial_block(plant, controller, SAMPLES)
    assert simulation == "stepper"
    for name in ("measured", "command", "excitation"):
        np.testing.assert_array_equal(getattr(block, name), getattr(stepper, name))
    assert plant.sample == SAMPLES


def test_trial_results_agree_and_say_how_they_were_simulated():
    config = _config(3)
    noise = noise_levels(config, "open_loop", None)
    block = run_population_trial(config, "open_loop", None, "healthy", 1, noise, simulation="block")
    stepper = run_population_trial(
        config, "open_loop", None, "healthy", 1, noise, simulation="stepper"
    )
    assert (block.simulation, stepper.simulation) == ("block", "stepper")
    np.testing.assert_array_equal(block.K_true, stepper.K_true)
    # identification amplifies the paths' rounding differences (1e-14 of the RMS)
    np.testing.assert_allclose(block.K, stepper.K, rtol=1e-9)
    with pytest.raises(ConfigError, match="unknown simulation 'fast'"):
        simulate_trial(*_steppers(config, "open_loop", None), SAMPLES, "fast")


def test_a_campaign_counts_its_stepper_fallbacks():
    small = {"samples": 800, "trials": 2}
    only_open = {"cases": ["open_loop"]}
    clipped = run_campaign(
        _config(3, force_limit=1.0).replace(trial=small, control=only_open), simulation="block"
    )
    assert clipped["simulation"] == {"method": "block", "stepper_fallbacks": 6}
    free = run_campaign(_config(3).replace(trial=small, control=only_open))  # block: the default
    assert free["simulation"] == {"method": "block", "stepper_fallbacks": 0}
    stepper = run_campaign(_config(3).replace(trial=small, control=only_open), simulation="stepper")
    assert stepper["simulation"] == {"method": "stepper", "stepper_fallbacks": 0}


def test_a_diverging_loop_raises_what_the_steppers_raise():
    config = _config(2)
    plant, controller = _steppers(config, "position", -50.0 * np.eye(2))
    with np.errstate(over="ignore"), pytest.raises(DataError, match="non-finite"):
        run_trial_block(plant, controller, SAMPLES)


def test_linear_recursion_is_the_state_recursion(rng):
    A = 0.3 * rng.standard_normal((4, 4))
    drive = rng.standard_normal((37, 4))
    x, expected = np.zeros(4), []
    for d in drive:
        x = A @ x + d
        expected.append(x)
    np.testing.assert_allclose(linear_recursion(A, drive), expected, rtol=0, atol=1e-13)
