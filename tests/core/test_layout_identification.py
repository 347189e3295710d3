"""Identifying any identifiable layout: M, D and K against the analytic truth.

Every record is an open-loop trial of the paper's 3 DOF chain (fixed structure), simulated
by the campaign's own plant and controller. The error of a matrix is
``||X_identified - X|| / ||X||`` (Frobenius).

The noisy bounds were fixed before these tests were first run, from the pilot of issue 27
(10,000 samples, 0.5 % noise, median of 10 seeds, relative errors M / D / K): with 4,000
samples and the median of 3 seeds, each bound is 6x the pilot's number (sqrt(10000/4000) =
1.6 for the shorter record, and a margin for 3 seeds instead of 10), rounded up.
"""

import dataclasses

import numpy as np
import pytest

from sma_nodes.core.dynamics.simulate import simulate_trial
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.era_example import era_example_from_config
from sma_nodes.core.experiment.offline_campaign import make_controller, make_plant, noise_levels
from sma_nodes.core.experiment.trial_setup import identification_settings
from sma_nodes.core.identification.era import EraSettings, era, robust_era
from sma_nodes.core.identification.identify import identify, stiffness_by_cbsi
from sma_nodes.core.identification.okid import okid
from sma_nodes.core.support.errors import IdentificationError

from .known_systems import random_stable_system

ACCELEROMETERS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]

#: name -> (sensors.channels, actuators.dofs, bounds on the M, D, K errors at 4,000 samples)
LAYOUTS = {
    # pilot 9.6e-4 / 1.1e-3 / 9.4e-4
    "today": (None, None, (6e-3, 7e-3, 6e-3)),
    # pilot 2.5e-4 / 6.7e-4 / 1.7e-4 (read before the update, Hankel from the 2nd Markov parameter)
    "accelerometers everywhere": (ACCELEROMETERS, None, (1.5e-3, 4e-3, 1e-3)),
    # pilot 5.9e-4 / 9.8e-4 / 7.8e-4
    "accelerometers, one actuator at mass 3": (ACCELEROMETERS, [3], (3.5e-3, 6e-3, 5e-3)),
    # pilot 6.4e-4 / 1.5e-3 / 5.6e-4
    "displacement, displacement, accelerometer": (
        [[1, "displacement"], [2, "displacement"], [3, "acceleration"]],
        None,
        (4e-3, 9e-3, 3.5e-3),
    ),
    # no pilot: today's bounds
    "velocities, actuators at masses 1 and 2": (
        [[1, "velocity"], [2, "velocity"], [3, "velocity"]],
        [1, 2],
        (6e-3, 7e-3, 6e-3),
    ),
}


def _config(name, noise, samples, seed=2004, cbsi="general"):
    channels, actuators, _ = LAYOUTS[name]
    return CampaignConfig().replace(
        structure={"scatter": "fixed"},
        sensors={"channels": channels, "measurement_noise": noise, "process_noise": noise},
        actuators={"dofs": actuators},
        trial={"samples": samples, "seed": seed},
        identification={"cbsi": cbsi},
    )


def _record(config):
    noise = noise_levels(config, "open_loop", None)
    truth, plant = make_plant(config, "healthy", 0, *noise)
    controller = make_controller(config, "open_loop", None, "healthy", 0)
    record = simulate_trial(plant, controller, config.trial.samples)[0]
    outputs = record.measured[:, list(config.layout.identified_channels)]
    return truth, record.excitation, outputs


def _errors(config):
    truth, u, y = _record(config)
    ident = identify(u, y, config.dt, identification_settings(config), layout=config.layout)
    model = ident.model
    return ident, [
        np.linalg.norm(getattr(model, name) - getattr(truth, name))
        / np.linalg.norm(getattr(truth, name))
        for name in "MDK"
    ]


@pytest.mark.parametrize("cbsi", ["general", "normal_mode"])
@pytest.mark.parametrize("name", LAYOUTS)
def test_noise_free_every_layout_is_identified_to_its_truth(name, cbsi):
    ident, errors = _errors(_config(name, 0.0, 2000, cbsi=cbsi))
    assert ident.quality == "validated"
    assert max(errors) <= 1e-9, errors
    assert all(k is not None for k in stiffness_by_cbsi(ident).values())


@pytest.mark.parametrize("cbsi", ["general", "normal_mode"])
@pytest.mark.parametrize("name", LAYOUTS)
def test_with_noise_every_layout_is_identified_within_its_stated_bounds(name, cbsi):
    errors = np.median(
        [_errors(_config(name, 0.005, 4000, seed=seed, cbsi=cbsi))[1] for seed in (1, 2, 3)],
        axis=0,
    )
    assert np.all(errors <= LAYOUTS[name][2]), (errors, LAYOUTS[name][2])


def test_before_update_accelerometers_need_the_hankel_matrix_from_the_second_markov_parameter():
    """The first Markov parameter Ca B + Da is no mode: started there, noise-free ERA fails."""
    config = _config("accelerometers everywhere", 0.0, 2000)
    _, u, y = _record(config)
    settings = EraSettings()
    markov = okid(u, y, 10, settings.rows + settings.cols + 1)
    with pytest.raises(IdentificationError, match="Hankel matrix has rank below 16"):
        robust_era(markov, 6, config.dt, settings)
    assert robust_era(markov, 6, config.dt, settings, delay=1).quality == "validated"


def test_a_record_that_does_not_fit_the_layout_is_refused():
    config = _config("accelerometers, one actuator at mass 3", 0.0, 2000)
    _, u, y = _record(config)
    with pytest.raises(
        IdentificationError,
        match="the layout identifies 3 outputs from 1 inputs, the record has 2 and 1",
    ):
        identify(u, y[:, :2], config.dt, identification_settings(config), layout=config.layout)


@pytest.mark.parametrize("delay", [0, 1])
def test_era_keeps_the_feedthrough_and_undoes_the_hankel_delay(rng, delay):
    truth = random_stable_system(rng)
    truth = dataclasses.replace(truth, D=rng.standard_normal(truth.D.shape))
    markov = truth.markov(20 + 20 + delay)
    model = era(markov, [6], 20, 20, truth.dt, delay=delay)[0][6]
    np.testing.assert_array_equal(model.D, truth.D)
    np.testing.assert_allclose(model.markov(10), truth.markov(10), rtol=0, atol=1e-10)


def test_the_stabilization_diagram_of_a_layout_reads_its_channels_and_delay():
    config = _config("accelerometers, one actuator at mass 3", 0.005, 4000)
    example = era_example_from_config(config, orders=[6, 8])
    assert (example["true_order"], example["outputs"], example["inputs"]) == (6, 3, 1)
    frequencies = sorted(abs(complex(*s)) / (2 * np.pi) for s in example["orders"]["6"])
    np.testing.assert_allclose(frequencies, example["true_frequencies_hz"], rtol=1e-3)
