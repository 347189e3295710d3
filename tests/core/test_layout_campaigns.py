"""The layout loops (every_channel, displacement_channels) as campaigns run them offline:
the compensated law, the block against the steppers, the truth a perfect identifier finds
through the layout's sensors, and what an identified trial finds."""

import dataclasses

import numpy as np
import pytest

from sma_nodes.core.control.layout_design import design_layout_gain
from sma_nodes.core.control.layout_loops import sensed_structure
from sma_nodes.core.dynamics.controller import ControllerStepper, ExcitationGenerator
from sma_nodes.core.dynamics.layout import Layout, output_equation
from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import (
    check_campaign_layout,
    run_campaign,
    run_population_trial,
)
from sma_nodes.core.experiment.trial_setup import (
    make_controller,
    make_plant,
    noise_levels,
    nominal_structure,
)
from sma_nodes.core.support.errors import ConfigError, DesignError

ACCELEROMETERS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]
LAYOUTS = {
    "accelerometers, one actuator at mass 3": ({"channels": ACCELEROMETERS}, {"dofs": [3]}, 2.0),
    "mixed, every actuator": (
        {"channels": [[1, "displacement"], [2, "acceleration"], [3, "velocity"]]},
        {"dofs": None},
        1.0,
    ),
    "accelerometers and two collocated kinds at masses 1 and 3": (
        {"channels": ACCELEROMETERS + [[1, "displacement"], [3, "velocity"]]},
        {"dofs": [1, 3]},
        1.2,
    ),
}


def _config(name, samples=3000, trials=3, fraction=0.8):
    sensors, actuators, mass_factor = LAYOUTS[name]
    return CampaignConfig().replace(
        sensors=sensors,
        actuators=actuators,
        trial={"samples": samples, "trials": trials},
        control={
            "cases": ["open_loop", "every_channel"],
            "target_stiffness_fraction": fraction,
            "target_mass_factor": mass_factor,
        },
    )


def _designed(config):
    model = nominal_structure(config)
    return design_layout_gain(
        model,
        config.dt,
        config.layout,
        "every_channel",
        config.control.target_stiffness_fraction,
        mass_factor=config.control.target_mass_factor,
    )


def test_the_compensated_law_solves_the_algebraic_loop():
    # u[k] = (I + F Da_hat)^-1 (u_c - F (y - Da_hat u[k-1])), computed here by hand
    rng = np.random.default_rng(7)
    F, Da = rng.standard_normal((2, 4)), rng.standard_normal((4, 2))
    compensated = np.hstack([F, -F @ Da])
    controller = ControllerStepper(
        "every_channel",
        compensated,
        ExcitationGenerator(2, 1.0, np.random.default_rng(3)),
        3,
        outputs=4,
    )
    expected_excitation = ExcitationGenerator(2, 1.0, np.random.default_rng(3))
    previous = np.zeros(2)
    for _ in range(3):
        y = rng.standard_normal(4)
        u_c, u = controller.command(y)
        np.testing.assert_array_equal(u_c, expected_excitation.next())
        expected = np.linalg.solve(np.eye(2) + F @ Da, u_c - F @ (y - Da @ previous))
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-14)
        # the command it sends is what its own law says with y - Da_hat u[k-1] in it
        np.testing.assert_allclose(u + F @ Da @ u, u_c - F @ y + F @ Da @ previous, atol=1e-12)
        previous = u


def test_a_layout_gain_of_the_wrong_shape_is_refused_in_one_line():
    with pytest.raises(
        DesignError, match=r"every_channel gain must be 1 x 3 .*or 1 x 4 compensated"
    ):
        ControllerStepper(
            "every_channel",
            np.zeros((1, 5)),
            ExcitationGenerator(1, 1.0, np.random.default_rng(3)),
            3,
            outputs=3,
        )


@pytest.mark.parametrize("name", LAYOUTS)
def test_the_block_runs_a_compensated_loop_as_the_steppers_do(name):
    config = _config(name)
    gain = _designed(config).controller_gain
    noise = noise_levels(config, "every_channel", gain)
    records = {}
    for simulation in ("block", "stepper"):
        _, plant = make_plant(config, "healthy", 0, *noise)
        controller = make_controller(config, "every_channel", gain, "healthy", 0)
        records[simulation], ran = simulate_trial(plant, controller, 3000, simulation)
        assert ran == simulation
    for field in ("measured", "command", "excitation"):
        block, stepper = getattr(records["block"], field), getattr(records["stepper"], field)
        scale = np.abs(stepper).max(axis=0)
        assert np.all(np.abs(block - stepper).max(axis=0) <= 1e-11 * scale), field


def test_an_open_loop_seen_through_accelerometers_is_the_structure():
    config = _config("accelerometers, one actuator at mass 3")
    structure = nominal_structure(config)
    seen = sensed_structure(structure, config.dt, config.layout, "open_loop", None)
    for name in ("M", "D", "K"):
        np.testing.assert_allclose(
            getattr(seen, name), getattr(structure, name), atol=1e-9 * np.abs(structure.K).max()
        )


def test_noise_levels_of_a_compensated_loop_are_its_stationary_rms():
    config = _config("accelerometers, one actuator at mass 3").replace(
        sensors={"noise_reference": "loop_signal"}
    )
    gain = _designed(config).controller_gain
    measurement, _ = noise_levels(config, "every_channel", gain)
    # the same loop, noise-free, simulated long: its accelerometers' RMS
    quiet = config.replace(sensors={"measurement_noise": 0.0, "process_noise": 0.0})
    _, plant = make_plant(quiet, "healthy", 0, *noise_levels(quiet, "every_channel", gain))
    controller = make_controller(quiet, "every_channel", gain, "healthy", 0)
    record, _ = simulate_trial(plant, controller, 40000)
    rms = np.sqrt(np.mean(record.measured[1000:] ** 2, axis=0))
    np.testing.assert_allclose(measurement / config.sensors.measurement_noise, rms, rtol=0.03)


@pytest.mark.parametrize("name", LAYOUTS)
def test_a_trial_of_a_layout_loop_identifies_what_its_sensors_see(name):
    config = _config(name, samples=4000)
    gain = _designed(config).controller_gain
    result = run_population_trial(
        config, "every_channel", gain, "healthy", 0, noise_levels(config, "every_channel", gain)
    )
    assert result.ok, result.note
    error = np.abs(result.K - result.K_true).max() / np.abs(result.K_true).max()
    assert error < 0.01, error


def test_accelerometers_fed_back_see_another_structure_than_the_displacements():
    # the hold: an accelerometer read before the update carries the force of the past period
    config = _config("accelerometers, one actuator at mass 3")
    design = _designed(config)
    structure = nominal_structure(config)
    seen = sensed_structure(
        structure, config.dt, config.layout, "every_channel", design.controller_gain
    )
    assert abs(design.achieved.M[2, 2] - 2.0) < 1e-9  # the displacements' M33: the target
    assert abs(seen.M[2, 2] - design.achieved.M[2, 2]) > 0.02
    assert np.abs(seen.K - design.achieved.K).max() > 0.1 * np.abs(structure.K).max()


def test_todays_layout_runs_the_layout_loops_as_its_own_modes():
    config = CampaignConfig().replace(
        trial={"samples": 1500, "trials": 3},
        control={"cases": ["full_state", "every_channel", "position", "displacement_channels"]},
    )
    cases = run_campaign(config)["cases"]
    for ours, today in (("every_channel", "full_state"), ("displacement_channels", "position")):
        assert cases[ours]["T"] == cases[today]["T"]
        assert cases[ours]["T_true"] == cases[today]["T_true"]
        assert cases[ours]["fed_back_channels"] == cases[today]["fed_back_channels"]


def test_a_campaign_a_layout_cannot_run_is_refused_before_any_work():
    accelerometers = CampaignConfig().replace(sensors={"channels": ACCELEROMETERS})
    with pytest.raises(
        ConfigError, match="displacement_channels loop of this layout assigns nothing"
    ):
        check_campaign_layout(accelerometers.replace(control={"cases": ["displacement_channels"]}))
    with pytest.raises(
        ConfigError,
        match="full_state feeds back .* use open_loop, every_channel or displacement_channels",
    ):
        check_campaign_layout(
            accelerometers.replace(control={"cases": ["open_loop", "full_state"]})
        )
    check_campaign_layout(accelerometers.replace(control={"cases": ["open_loop", "every_channel"]}))


def test_the_controller_compensates_with_the_design_models_feedthrough():
    config = _config("accelerometers, one actuator at mass 3")
    design = _designed(config)
    model = nominal_structure(config)
    np.testing.assert_array_equal(design.feedthrough, output_equation(model, config.layout)[1])
    np.testing.assert_array_equal(
        design.controller_gain, np.hstack([design.gain, -design.gain @ design.feedthrough])
    )
    assert Layout.every_mass(3).is_every_mass


def _identified_like(model, index, scale=2e-3):
    """The ``index``-th of a sequence of unsymmetric perturbations, as identified models are."""
    rng = np.random.default_rng(0)
    for _ in range(index + 1):
        M, D, K = (
            X + rng.standard_normal(X.shape) * scale * np.abs(X).max()
            for X in (model.M, model.D, model.K)
        )
    return dataclasses.replace(model, M=M, D=D, K=K)


def test_a_target_the_solver_cannot_reach_is_met_in_least_squares_where_allowed():
    config = _config("mixed, every actuator")
    # 0.05 K on K11 is out of reach (K11 > 10): the nearest K11 and D33 the bound allows lie
    # near it, where the exact solve from the continuous start stopped in a local minimum for
    # 4 of these 40 identified-like models on one CPU (which ones depends on its rounding)
    exact = design_layout_gain(
        nominal_structure(config),
        config.dt,
        config.layout,
        "every_channel",
        0.05,
        mass_factor=2.0,
        nearest=True,
    )
    assert "least squares on the assigned entries" not in exact.choice
    assert exact.assignment_error() < 1e-9
    for index in range(40):
        model = _identified_like(nominal_structure(config), index)
        arguments = (model, config.dt, config.layout, "every_channel", 0.05)
        design = design_layout_gain(*arguments, mass_factor=2.0, nearest=True)
        assert design.spectral_radius < 1
        if "only in least squares on the assigned entries: largest miss" in design.choice:
            miss = float(design.choice.rsplit("largest miss ", 1)[1].split(" ")[0])
            # the miss it states is the design's own, on the assigned blocks
            assert 1e-3 < miss < 0.5
            assert design.assignment_error() == pytest.approx(miss, rel=1e-2)
        else:
            assert design.assignment_error() < 1e-9, index
