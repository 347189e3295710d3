import numpy as np
import pytest

from sma_nodes.core.control.design import closed_loop, design_gain
from sma_nodes.core.dynamics.controller import ControllerStepper, ExcitationGenerator
from sma_nodes.core.dynamics.plant import PlantStepper, stationary_rms
from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.dynamics.steppers import run_steppers
from sma_nodes.core.dynamics.structure import chain_stiffness, chain_structure, damage_springs
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.trial_setup import make_controller, make_plant, noise_levels
from sma_nodes.core.support.errors import DataError, DesignError, StructureError

from .known_systems import simulate

CONFIG = CampaignConfig().replace(trial={"samples": 600, "trials": 2})


def test_chain_stiffness_matrix():
    np.testing.assert_array_equal(
        chain_stiffness([1.0, 2.0, 3.0]), [[3, -2, 0], [-2, 5, -3], [0, -3, 3]]
    )


def test_damage_weakens_one_spring():
    np.testing.assert_allclose(damage_springs([10.0, 10.0, 10.0], 3, 0.01), [10.0, 10.0, 9.9])
    with pytest.raises(StructureError, match="1..3"):
        damage_springs([10.0] * 3, 4, 0.01)
    with pytest.raises(StructureError, match=r"\[0, 1\)"):
        damage_springs([10.0] * 3, 1, 1.0)


@pytest.mark.parametrize("masses, springs", [(1.0, -10.0), (0.0, 10.0), ([1.0, np.nan], 10.0)])
def test_unphysical_structures_are_refused(masses, springs):
    with pytest.raises(StructureError, match="finite and positive"):
        chain_structure(masses, springs, dofs=2)


@pytest.mark.parametrize("mode", ["open_loop", "full_state", "position"])
def test_noise_free_steppers_equal_the_closed_loop_system(paper_structure, mode, rng):
    plant_model = sampled_structure(paper_structure, 0.2)
    gain = None if mode == "open_loop" else design_gain(paper_structure, 0.2, mode, 0.05).gain
    plant = PlantStepper(plant_model, 0.0, 0.0, np.random.default_rng(1), np.random.default_rng(2))
    controller = ControllerStepper(
        mode, gain, ExcitationGenerator(3, 1.0, np.random.default_rng(3)), 3
    )
    record = run_steppers(plant, controller, 400)
    expected = simulate(closed_loop(plant_model, gain, mode), record.excitation)
    np.testing.assert_allclose(
        record.displacements, expected, rtol=0, atol=1e-12 * np.abs(expected).max()
    )


def test_the_command_is_the_control_law_on_the_noisy_sample(paper_structure):
    design = design_gain(paper_structure, 0.2, "full_state", 0.05)
    _, plant = make_plant(CONFIG, "healthy", 0, *noise_levels(CONFIG, "full_state", design.gain))
    record = run_steppers(
        plant, make_controller(CONFIG, "full_state", design.gain, "healthy", 0), 300
    )
    np.testing.assert_allclose(
        record.command, record.excitation - record.measured @ design.gain.T, rtol=0, atol=1e-12
    )


def test_trials_are_reproducible_and_independent():
    noise = noise_levels(CONFIG, "open_loop", None)

    def record(population, trial):
        _, plant = make_plant(CONFIG, population, trial, *noise)
        return run_steppers(
            plant, make_controller(CONFIG, "open_loop", None, population, trial), 200
        )

    first, again, other = record("healthy", 1), record("healthy", 1), record("healthy", 2)
    np.testing.assert_array_equal(first.measured, again.measured)
    np.testing.assert_array_equal(first.excitation, again.excitation)
    assert not np.allclose(first.excitation, other.excitation)
    assert not np.allclose(record("damaged", 1).excitation, first.excitation)


def test_stationary_rms_matches_a_long_simulation(paper_structure):
    model = sampled_structure(paper_structure, 0.2)
    plant = PlantStepper(model, 0.0, 0.0, np.random.default_rng(1), np.random.default_rng(2))
    controller = ControllerStepper(
        "open_loop", None, ExcitationGenerator(3, 1.0, np.random.default_rng(3)), 3
    )
    record = run_steppers(plant, controller, 40000)
    empirical = np.sqrt(np.mean(record.measured[1000:] ** 2, axis=0))
    np.testing.assert_allclose(empirical, stationary_rms(model.A, model.B, model.C, 1.0), rtol=0.05)


def test_noise_levels_follow_the_reference(paper_structure):
    gain = design_gain(paper_structure, 0.2, "position", 0.05).gain
    open_meas, open_proc = noise_levels(CONFIG, "open_loop", None)
    floor_meas, _ = noise_levels(CONFIG, "position", gain)
    loop_meas, _ = noise_levels(
        CONFIG.replace(sensors={"noise_reference": "loop_signal"}), "position", gain
    )
    model = sampled_structure(paper_structure, 0.2)
    np.testing.assert_allclose(open_meas, 0.005 * stationary_rms(model.A, model.B, model.C, 1.0))
    np.testing.assert_allclose(open_proc, 0.005)
    np.testing.assert_array_equal(floor_meas, open_meas)
    # the softened loop moves more (2.6 x here, its damping is higher too), so does its signal-relative noise
    assert np.all(loop_meas[:3] > 2 * open_meas[:3])


def test_steppers_refuse_malformed_samples(paper_structure):
    plant = PlantStepper(
        sampled_structure(paper_structure, 0.2),
        0.0,
        0.0,
        np.random.default_rng(1),
        np.random.default_rng(2),
    )
    with pytest.raises(DataError, match="3 entries"):
        plant.step(np.zeros(2))
    with pytest.raises(DataError, match="non-finite"):
        plant.step(np.array([0.0, np.nan, 0.0]))
    controller = ControllerStepper(
        "position", np.zeros((3, 3)), ExcitationGenerator(3, 1.0, np.random.default_rng(3)), 3
    )
    with pytest.raises(DataError, match="6 entries"):
        controller.command(np.zeros(3))
    with pytest.raises(DesignError, match=r"shape \(3, 3\)"):
        ControllerStepper(
            "position", np.zeros((3, 6)), ExcitationGenerator(3, 1.0, np.random.default_rng(3)), 3
        )
    with pytest.raises(DesignError, match="unknown feedback mode"):
        ControllerStepper(
            "velocity", None, ExcitationGenerator(3, 1.0, np.random.default_rng(3)), 3
        )


def test_force_limit_saturates_the_command(paper_structure):
    controller = ControllerStepper(
        "position",
        -5.0 * np.eye(3),
        ExcitationGenerator(3, 0.0, np.random.default_rng(3)),
        3,
        force_limit=2.0,
    )
    _, u = controller.command(np.array([1.0, -1.0, 0.1, 0, 0, 0]))
    np.testing.assert_allclose(u, [2.0, -2.0, 0.5])
