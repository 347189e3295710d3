"""One trial's random streams, its true structure, and its plant and controller.

The offline campaign and the nodes build every trial from these factories,
so a trial in the graph draws exactly what the same trial offline draws.
Every trial has its own random streams, keyed by (population, trial,
stream): the cases of one population share structures, excitation and noise
draws (common random numbers); healthy and damaged populations are
independent draws.
"""

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from sma_msgs_py.labels import POPULATIONS

from ..control.design import closed_loop
from ..dynamics.controller import (
    FEEDBACK_MODES,
    ControllerStepper,
    ExcitationGenerator,
    FeedbackLaw,
)
from ..dynamics.plant import PlantStepper, stationary_rms
from ..dynamics.statespace import sampled_structure
from ..dynamics.structure import Structure, chain_structure, damage_springs, scatter_springs
from ..identification.era import EraSettings
from ..identification.identify import IdentificationSettings
from .config import CampaignConfig

__all__ = [
    "POPULATIONS",
    "trial_streams",
    "campaign_damage",
    "trial_springs",
    "trial_structure",
    "nominal_structure",
    "identification_settings",
    "noise_levels",
    "make_plant",
    "make_controller",
]

_STREAMS = ("scatter", "measurement", "process", "excitation")


def trial_streams(seed: int, population: str, trial: int) -> dict:
    """The four independent generators of one trial: scatter, measurement, process, excitation."""
    key = POPULATIONS.index(population)
    return {
        name: np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, trial, index)))
        for index, name in enumerate(_STREAMS)
    }


def campaign_damage(config: CampaignConfig, population: str) -> tuple[int, float] | None:
    """``(spring, fraction)`` the campaign injects in a population, or None."""
    return (config.damage.spring, config.damage.fraction) if population == "damaged" else None


def trial_springs(
    config: CampaignConfig, population: str, trial: int, damage: tuple[int, float] | None = None
) -> np.ndarray:
    """The true springs of a trial: nominal, plus scatter, minus ``damage = (spring, fraction)``."""
    s = config.structure
    springs = np.broadcast_to(np.asarray(s.stiffness, float), (s.dofs,))
    if s.scatter == "per_trial" and s.stiffness_std > 0:
        springs = scatter_springs(
            springs, s.stiffness_std, trial_streams(config.trial.seed, population, trial)["scatter"]
        )
    if damage is not None:
        springs = damage_springs(springs, *damage)
    return np.array(springs)


def trial_structure(config: CampaignConfig, springs: ArrayLike) -> Structure:
    """The chain of ``springs``, its actuators those of the config's layout."""
    s = config.structure
    chain = chain_structure(s.mass, springs, s.damping_alpha, s.damping_beta, dofs=s.dofs)
    return dataclasses.replace(chain, B=config.layout.input_matrix())


def nominal_structure(config: CampaignConfig) -> Structure:
    """The nominal chain (no scatter, no damage), its actuators those of the config's layout."""
    s = config.structure
    return trial_structure(config, np.broadcast_to(np.asarray(s.stiffness, float), (s.dofs,)))


def identification_settings(config: CampaignConfig) -> IdentificationSettings:
    i = config.identification
    era = EraSettings(
        rows=i.hankel_rows,
        cols=i.hankel_cols,
        validation_orders=tuple(i.validation_orders),
        method=i.era_method,
        eigenvalue_tolerance=i.eigenvalue_tolerance,
        mac_threshold=i.mac_threshold,
        residue_tolerance=i.residue_tolerance,
    )
    return IdentificationSettings(observer_order=i.observer_order, era=era, cbsi=i.cbsi)


def noise_levels(
    config: CampaignConfig, mode: str, gain: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Absolute noise stds ``(measurement (q,), process (r,))`` of a case.

    Each channel's signal RMS is the analytic stationary one of the nominal
    healthy structure under the excitation, as that channel reads it: in the
    case's own loop (``loop_signal``) or in open loop (``open_loop_signal``).
    """
    nominal = sampled_structure(
        trial_structure(
            config, np.broadcast_to(config.structure.stiffness, (config.structure.dofs,))
        ),
        config.dt,
        config.layout,
    )
    if config.sensors.noise_reference == "open_loop_signal" or mode == "open_loop":
        A, B = nominal.A, nominal.B  # the closed loop of open_loop is the plant itself
    elif mode in FEEDBACK_MODES:
        loop = closed_loop(nominal, gain, mode)
        A, B = loop.A, loop.B
    else:
        law = FeedbackLaw(mode, gain, nominal.B.shape[1], nominal.C.shape[0])
        A, B = law.sensed_loop(nominal.A, nominal.B, nominal.C)
    rms = stationary_rms(A, B, nominal.C, config.trial.excitation_std)
    return config.sensors.measurement_noise * rms, np.full(
        nominal.B.shape[1], config.sensors.process_noise * config.trial.excitation_std
    )


def make_plant(
    config: CampaignConfig,
    population: str,
    trial: int,
    measurement_std: ArrayLike,
    process_std: ArrayLike,
    damage: tuple[int, float] | None = None,
) -> tuple[Structure, PlantStepper]:
    """The true structure of one trial and its plant stepper, with its own noise streams.

    Returns
    -------
    structure : Structure
    plant : PlantStepper
    """
    streams = trial_streams(config.trial.seed, population, trial)
    structure = trial_structure(config, trial_springs(config, population, trial, damage))
    plant = PlantStepper(
        sampled_structure(structure, config.dt, config.layout),
        measurement_std,
        process_std,
        streams["measurement"],
        streams["process"],
    )
    return structure, plant


def make_controller(
    config: CampaignConfig, mode: str, gain: np.ndarray | None, population: str, trial: int
) -> ControllerStepper:
    """The controller stepper of one trial, with its own excitation stream."""
    streams = trial_streams(config.trial.seed, population, trial)
    layout = config.layout
    excitation = ExcitationGenerator(
        layout.inputs, config.trial.excitation_std, streams["excitation"]
    )
    limit = config.control.force_limit if config.control.force_limit is not None else math.inf
    return ControllerStepper(
        mode, gain, excitation, layout.dofs, force_limit=limit, outputs=layout.outputs
    )
