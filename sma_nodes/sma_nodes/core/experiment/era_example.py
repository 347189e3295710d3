"""The ERA stabilization diagram's data for one open-loop trial of a campaign, re-simulated."""

from collections.abc import Iterable

import numpy as np
from scipy.linalg import eigh

from ..dynamics.steppers import run_steppers
from ..identification.stabilization import era_example_from_record
from .config import CampaignConfig
from .trial_setup import (
    campaign_damage,
    identification_settings,
    make_controller,
    make_plant,
    noise_levels,
)

__all__ = ["era_example_from_config"]


def era_example_from_config(
    config: CampaignConfig,
    population: str = "healthy",
    trial: int = 0,
    orders: Iterable[int] | None = None,
) -> dict:
    """The ERA stabilization data (:func:`~.identification.stabilization.era_example_from_record`)
    of one open-loop trial of a campaign, re-simulated.

    The trial is the campaign's own (same random streams); its true natural
    frequencies ``sqrt(eig(K, M)) / 2 pi`` are included as reference lines.
    """
    noise = noise_levels(config, "open_loop", None)
    truth, plant = make_plant(
        config, population, trial, *noise, damage=campaign_damage(config, population)
    )
    record = run_steppers(
        plant, make_controller(config, "open_loop", None, population, trial), config.trial.samples
    )
    frequencies = np.sqrt(eigh(truth.K, truth.M, eigvals_only=True)) / (2 * np.pi)
    layout = config.layout
    example = era_example_from_record(
        record.excitation,
        record.measured[:, list(layout.identified_channels)],
        config.dt,
        identification_settings(config),
        orders,
        frequencies,
        layout,
    )
    example["source"] = f"open-loop {population} trial {trial}"
    return example
