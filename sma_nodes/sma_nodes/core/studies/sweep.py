"""Detection-power sweeps: the sweep file, its grid of campaigns, and their statistics.

A sweep file is a campaign config plus a ``sweep:`` section::

    sweep:
      grid:                      # dotted campaign keys -> values; the full product
        damage.fraction: [0.0, 0.01]
        structure.scatter: [fixed, per_trial]
      repeats: 8
      significance: 0.01
      seeding: common            # or independent

Every grid point runs ``repeats`` whole campaigns. With ``seeding: common``
(the default) repeat ``r`` of every point uses seed ``trial.seed + r``: the
points share their structures and noise draws, so differences between points
are paired and their rates may be compared point by point, but outcomes at
different points are dependent (repeat ``r``'s hits are nested across damage
fractions) and a curve fitted across points must not treat them as
independent. With ``seeding: independent`` every campaign gets its own seed
(:func:`campaign_seed` of its point and repeat): outcomes at different points
are independent, as a fitted curve (a POD) needs. The loops of one campaign
share their draws either way.

An element counts as detected in a campaign when ``p < significance`` and ``T > 0``; over the
repeats of a point this gives a detection rate with a 95 % Wilson interval.
Everything here is pure: the running and storing is :mod:`sma_nodes.campaign.sweep`.
"""

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from statsmodels.stats.proportion import proportion_confint

from ..experiment.config import CampaignConfig, config_from_dict
from ..experiment.keys import Number, check_section, choice, config_key, nested_keys, read_yaml
from ..experiment.offline_campaign import check_campaign_layout
from ..statistics.detection import DEFAULT_SIGNIFICANCE, detected_elements, signed_t, true_t
from ..support.errors import ConfigError

__all__ = [
    "MAX_CAMPAIGNS",
    "SEEDINGS",
    "campaign_seed",
    "significance_key",
    "SweepSettings",
    "Sweep",
    "sweep_from_dict",
    "load_sweep",
    "wilson_interval",
    "campaign_detections",
    "point_summary",
    "damaged_element",
]

#: Campaigns a sweep may hold without ``force``.
MAX_CAMPAIGNS = 10_000
_CONFIDENCE = 0.95
#: How the campaigns of a sweep are seeded (see the module docstring).
SEEDINGS = ("common", "independent")


def significance_key(meaning: str) -> Any:
    """The ``significance`` key of a study's section: the p below which an element is ``meaning``.

    Parameters
    ----------
    meaning : str
        What such an element is called in the study (``detected``, ``a hit``).

    Returns
    -------
    dataclasses.Field
        A :func:`~sma_nodes.core.experiment.keys.config_key` in (0, 1), by default
        :data:`~sma_nodes.core.statistics.detection.DEFAULT_SIGNIFICANCE`.
    """
    return config_key(
        DEFAULT_SIGNIFICANCE,
        Number(0, 1, low_open=True, high_open=True),
        f"p below which an element is {meaning}",
    )


def campaign_seed(seed: int, settings: dict, repeat: int) -> int:
    """An independent seed for repeat ``repeat`` at grid point ``settings`` of root ``seed``.

    A hash of the three, so it does not depend on the grid's order or size
    and no two points or repeats share their random streams.
    """
    text = json.dumps([seed, settings, repeat], sort_keys=True)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


def _grid(value):
    if not isinstance(value, dict) or not value:
        raise ValueError(
            "expected a non-empty mapping of dotted campaign keys to lists of values, got "
            f"{value!r}"
        )
    for key, values in value.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{key}: expected a non-empty list of values, got {values!r}")
        if len({repr(v) for v in values}) != len(values):
            raise ValueError(f"{key}: values repeat: {values}")
    return {key: tuple(values) for key, values in value.items()}


@dataclass(frozen=True)
class SweepSettings:
    """The ``sweep:`` section of a sweep file."""

    grid: dict = config_key(
        None, _grid, "dotted campaign keys -> lists of values; the sweep is their product"
    )
    repeats: int = config_key(8, Number(1, integer=True), "independent campaigns per grid point")
    significance: float = significance_key("detected")
    seeding: str = config_key(
        "common",
        choice(SEEDINGS),
        "common: repeat r has seed trial.seed + r at every point; independent: a seed per campaign",
    )


def _apply(data: dict, settings: dict) -> dict:
    """A campaign dict with the dotted ``settings`` written in (a deep-enough copy)."""
    data = {section: dict(values or {}) for section, values in data.items()}
    plain = {dotted: list(v) if isinstance(v, tuple) else v for dotted, v in settings.items()}
    return nested_keys(plain, into=data)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base campaign and its grid.

    Attributes
    ----------
    base : CampaignConfig
        The campaign at the keys the grid leaves alone.
    settings : SweepSettings
    """

    base: CampaignConfig
    settings: SweepSettings

    @property
    def points(self) -> list:
        """Every grid point's settings ``{dotted key: value}``, in file order, last key fastest."""
        grid = self.settings.grid
        return [dict(zip(grid, values)) for values in itertools.product(*grid.values())]

    @property
    def campaigns(self) -> int:
        return len(self.points) * self.settings.repeats

    def campaign_config(self, settings: dict, repeat: int) -> CampaignConfig:
        """The campaign of one repeat of one point: its settings and its seed (see ``seeding``)."""
        config = config_from_dict(_apply(self.base.to_dict(), settings))
        if self.settings.seeding == "independent":
            return config.replace(
                trial={"seed": campaign_seed(config.trial.seed, settings, repeat)}
            )
        return config.replace(trial={"seed": config.trial.seed + repeat})

    def to_dict(self) -> dict:
        return {
            "grid": {k: list(v) for k, v in self.settings.grid.items()},
            "repeats": self.settings.repeats,
            "significance": self.settings.significance,
            "seeding": self.settings.seeding,
        }


def _point_error(source: str, settings: dict, base: dict):
    """The one-line problem of a grid point, or None."""
    marker = "\x00"
    try:
        check_campaign_layout(config_from_dict(_apply(base, settings), source=marker))
    except ConfigError as exc:
        where = ", ".join(f"{k} = {v!r}" for k, v in settings.items())
        return f"{source}: sweep.grid: {where}: {str(exc).removeprefix(marker + ': ')}"
    return None


def sweep_from_dict(data: object, source: str = "sweep", force: bool = False) -> Sweep:
    """Validate a parsed sweep file; ``source`` prefixes every error message.

    Raises
    ------
    ConfigError
        On a bad campaign key or ``sweep:`` key, a grid key that is not a
        campaign key or a value it rejects (one line naming the key and the
        value), an empty grid, ``repeats < 1``, or more than
        :data:`MAX_CAMPAIGNS` campaigns without ``force``.
    """
    if not isinstance(data, dict) or "sweep" not in data:
        raise ConfigError(
            f"{source}: a sweep file needs a sweep: section (grid, repeats, significance)"
        )
    data = dict(data)
    settings = check_section(SweepSettings, data.pop("sweep"), source, "sweep")
    if settings.grid is None:
        raise ConfigError(
            f"{source}: sweep.grid: missing; give at least one dotted campaign key with its values"
        )
    base = config_from_dict(data, source)
    base_dict = base.to_dict()
    for dotted, values in settings.grid.items():
        key = dotted.partition(".")[2]
        if not key or "." in key:
            raise ConfigError(
                f"{source}: sweep.grid: {dotted}: expected a campaign key as section.key"
            )
        for value in values:
            problem = _point_error(source, {dotted: value}, base_dict)
            if problem:
                raise ConfigError(problem)
    sweep = Sweep(base, settings)
    if sweep.campaigns > MAX_CAMPAIGNS and not force:
        raise ConfigError(
            f"{source}: sweep: {len(sweep.points)} points x {settings.repeats} repeats = "
            f"{sweep.campaigns} campaigns, more than {MAX_CAMPAIGNS:,}; pass --force to run them"
        )
    for point in sweep.points:  # combinations (e.g. damage.spring against structure.dofs)
        problem = _point_error(source, point, base_dict)
        if problem:
            raise ConfigError(problem)
    return sweep


def load_sweep(path: str | Path, force: bool = False) -> Sweep:
    """Read and validate a sweep YAML file (see :func:`sweep_from_dict`)."""
    return sweep_from_dict(read_yaml(path), source=str(path), force=force)


# --------------------------------------------------------------------------- statistics


def wilson_interval(successes: int, trials: int, confidence: float = _CONFIDENCE) -> tuple:
    """Wilson score interval ``(low, high)`` of a binomial proportion (statsmodels'
    ``proportion_confint``); ``(0, 1)`` for no trials."""
    if trials == 0:
        return 0.0, 1.0
    low, high = proportion_confint(successes, trials, alpha=1 - confidence, method="wilson")
    # exact bounds at the ends: statsmodels' rounding puts a 0 (1) rate ulps outside its interval
    return (0.0 if successes == 0 else float(low)), (1.0 if successes == trials else float(high))


def campaign_detections(document: dict, significance: float) -> dict:
    """Per case of one campaign's ``results.json``: detections, ``T``, ``T_true`` and K error.

    Returns
    -------
    dict
        ``case -> {"detected": [bool per K_ii], "T": ndarray, "T_true": ndarray,
        "K_error": float or None}``; infinite ``T`` carry the sign of the
        mean difference; ``K_error`` is the mean identification error of the
        healthy and damaged populations.
    """
    out = {}
    for case, result in document["cases"].items():
        healthy, damaged = result["healthy"], result["damaged"]
        T = signed_t(result["T"], healthy["K_diag"], damaged["K_diag"])
        T_true = true_t(result)
        errors = [e for e in (healthy["K_error_mean"], damaged["K_error_mean"]) if e is not None]
        out[case] = {
            "detected": detected_elements(result["p"], T, significance).tolist(),
            "T": T,
            "T_true": T_true,
            "K_error": float(np.mean(errors)) if errors else None,
        }
    return out


def _moments(rows: np.ndarray):
    """Per-column mean and std (ddof 1; 0 for one row); ``None`` where a value is infinite."""

    def plain(values):
        return [float(v) if np.isfinite(v) else None for v in values]

    with np.errstate(invalid="ignore"):
        mean = rows.mean(axis=0)
        std = rows.std(axis=0, ddof=1) if rows.shape[0] > 1 else np.zeros(rows.shape[1])
    infinite = ~np.all(np.isfinite(rows), axis=0)
    return plain(np.where(infinite, np.inf, mean)), plain(np.where(infinite, np.inf, std))


def point_summary(settings: dict, outcomes: list, significance: float) -> dict:
    """The ``sweep.json`` entry of one grid point.

    Parameters
    ----------
    settings : dict
        The point's grid settings.
    outcomes : list
        One entry per repeat: the :func:`campaign_detections` of a finished
        campaign, or a string (why the campaign failed).
    significance : float

    Returns
    -------
    dict
        ``{"settings", "repeats", "failed", "errors", "cases": {case: {"detection_rate",
        "detection_ci", "detections", "T_mean", "T_std", "T_true_mean", "T_true_std",
        "K_error_mean"}}}``; means and stds with an infinite value are ``null``.
    """
    done = [o for o in outcomes if not isinstance(o, str)]
    errors = sorted({o for o in outcomes if isinstance(o, str)})
    cases = {}
    for case in done[0] if done else {}:
        detected = np.array([o[case]["detected"] for o in done], bool)
        hits = detected.sum(axis=0)
        T_mean, T_std = _moments(np.array([o[case]["T"] for o in done]))
        true_mean, true_std = _moments(np.array([o[case]["T_true"] for o in done]))
        k_errors = [o[case]["K_error"] for o in done if o[case]["K_error"] is not None]
        cases[case] = {
            "detection_rate": (hits / len(done)).tolist(),
            "detection_ci": [list(wilson_interval(int(h), len(done))) for h in hits],
            "detections": hits.tolist(),
            "T_mean": T_mean,
            "T_std": T_std,
            "T_true_mean": true_mean,
            "T_true_std": true_std,
            "K_error_mean": float(np.mean(k_errors)) if k_errors else None,
        }
    return {
        "settings": dict(settings),
        "repeats": len(done),
        "failed": len(outcomes) - len(done),
        "errors": errors,
        "cases": cases,
    }


def damaged_element(config: dict) -> int:
    """0-based diagonal element of the damaged spring itself (``K_ss`` for spring ``s``)."""
    return config["damage"]["spring"] - 1
