"""The sweep file, the Wilson interval and the per-point statistics (no campaigns run)."""

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from sma_nodes.core.studies.sweep import (
    campaign_detections,
    point_summary,
    sweep_from_dict,
    wilson_interval,
)
from sma_nodes.core.support.errors import ConfigError


def _sweep(grid, **section):
    return {
        "trial": {"samples": 800, "trials": 3},
        "damage": {"spring": 1},
        "sweep": {"grid": grid, **section},
    }


@pytest.mark.parametrize("successes, trials", [(0, 8), (1, 8), (4, 8), (8, 8), (3, 17), (0, 1)])
def test_wilson_interval_matches_scipy(successes, trials):
    expected = binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(successes, trials)
    assert low == pytest.approx(expected.low, abs=1e-12)
    assert high == pytest.approx(expected.high, abs=1e-12)
    assert low <= successes / trials <= high


@pytest.mark.parametrize(
    "successes, trials, low, high",
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_gives_newcombes_published_values(successes, trials, low, high):
    """Newcombe (1998), Statistics in Medicine 17:857-872: the paper's four worked examples by its
    method 3 (Wilson's score interval, no continuity correction), printed to four decimals."""
    assert wilson_interval(successes, trials, 0.95) == pytest.approx((low, high), abs=5e-5)


def test_grid_is_the_full_product_in_file_order():
    sweep = sweep_from_dict(
        _sweep(
            {"damage.fraction": [0.0, 0.01], "structure.scatter": ["fixed", "per_trial"]}, repeats=3
        )
    )
    assert sweep.points == [
        {"damage.fraction": 0.0, "structure.scatter": "fixed"},
        {"damage.fraction": 0.0, "structure.scatter": "per_trial"},
        {"damage.fraction": 0.01, "structure.scatter": "fixed"},
        {"damage.fraction": 0.01, "structure.scatter": "per_trial"},
    ]
    assert sweep.campaigns == 12
    config = sweep.campaign_config(sweep.points[3], 2)
    assert (config.damage.fraction, config.structure.scatter, config.trial.seed) == (
        0.01,
        "per_trial",
        2004 + 2,
    )
    assert config.trial.samples == 800  # the base point's keys stay


def test_independent_seeding_gives_every_campaign_its_own_seed():
    grid = {"damage.fraction": [0.0, 0.01, 0.02]}
    common = sweep_from_dict(_sweep(grid, repeats=4))
    independent = sweep_from_dict(_sweep(grid, repeats=4, seeding="independent"))
    assert common.to_dict()["seeding"] == "common"

    def seeds(sweep):
        return [[sweep.campaign_config(p, r).trial.seed for r in range(4)] for p in sweep.points]

    # common: repeat r has seed 2004 + r at every point (nested outcomes across fractions)
    assert seeds(common) == [[2004, 2005, 2006, 2007]] * 3
    drawn = [seed for row in seeds(independent) for seed in row]
    assert len(set(drawn)) == 12 and not set(drawn) & set(range(2004, 2008))
    # a seed depends on its point and repeat only, not on the grid around it
    alone = sweep_from_dict(_sweep({"damage.fraction": [0.02]}, repeats=4, seeding="independent"))
    assert seeds(alone)[0] == seeds(independent)[2]


def test_cbsi_variant_may_be_on_the_grid():
    sweep = sweep_from_dict(_sweep({"identification.cbsi": ["general", "normal_mode"]}))
    assert [sweep.campaign_config(p, 0).identification.cbsi for p in sweep.points] == [
        "general",
        "normal_mode",
    ]


@pytest.mark.parametrize(
    "grid, section, message",
    [
        (
            {"damage.fractoin": [0.01]},
            {},
            r"f\.yaml: sweep\.grid: damage\.fractoin = 0\.01: damage\.fractoin: unknown key",
        ),
        (
            {"damage.fraction": ["big"]},
            {},
            r"f\.yaml: sweep\.grid: damage\.fraction = 'big': damage\.fraction: expected a number",
        ),
        (
            {"damage.fraction": [0.01, 1.5]},
            {},
            r"f\.yaml: sweep\.grid: damage\.fraction = 1\.5: damage\.fraction: must be < 1",
        ),
        (
            {"identification.cbsi": ["modal"]},
            {},
            r"sweep\.grid: identification\.cbsi = 'modal': .*expected one of general, normal_mode",
        ),
        (
            {"fraction": [0.01]},
            {},
            r"f\.yaml: sweep\.grid: fraction: expected a campaign key as section\.key",
        ),
        (
            {"structure.dofs": [2, 3], "damage.spring": [1, 3]},
            {},
            r"structure\.dofs = 2, damage\.spring = 3: damage\.spring: must be in 1\.\.2",
        ),
        ({}, {}, r"f\.yaml: sweep\.grid: expected a non-empty mapping"),
        ({"damage.fraction": []}, {}, r"sweep\.grid: damage\.fraction: expected a non-empty list"),
        (
            {"damage.fraction": [0.01]},
            {"repeats": 0},
            r"f\.yaml: sweep\.repeats: must be >= 1, got 0",
        ),
        ({"damage.fraction": [0.01]}, {"significance": 1.0}, r"sweep\.significance: must be < 1"),
        ({"damage.fraction": [0.01]}, {"repeat": 3}, r"sweep\.repeat: unknown key"),
        (
            {"damage.fraction": [0.01]},
            {"seeding": "paired"},
            r"sweep\.seeding: expected one of common, independent, got 'paired'",
        ),
    ],
)
def test_bad_sweep_sections_name_file_key_and_value(grid, section, message):
    with pytest.raises(ConfigError, match=message):
        sweep_from_dict(_sweep(grid, **section), source="f.yaml")


def test_a_sweep_file_needs_a_sweep_section_and_valid_campaign_keys():
    with pytest.raises(ConfigError, match="f.yaml: a sweep file needs a sweep: section"):
        sweep_from_dict({"trial": {"samples": 800}}, source="f.yaml")
    with pytest.raises(ConfigError, match="f.yaml: sweep.grid: missing"):
        sweep_from_dict({"sweep": {"repeats": 2}}, source="f.yaml")
    with pytest.raises(ConfigError, match="f.yaml: trial.samples: expected an integer"):
        sweep_from_dict(
            {"trial": {"samples": "many"}, "sweep": {"grid": {"damage.fraction": [0.0]}}},
            source="f.yaml",
        )


def test_more_than_ten_thousand_campaigns_need_force():
    data = _sweep({"trial.seed": list(range(1251))}, repeats=8)
    with pytest.raises(
        ConfigError,
        match="1251 points x 8 repeats = 10008 campaigns, more than 10,000; pass --force",
    ):
        sweep_from_dict(data)
    assert sweep_from_dict(data, force=True).campaigns == 10008


def _document(
    T, p, T_true, healthy_means=(10.0, 10.0, 10.0), damaged_means=(10.0, 9.9, 9.9), error=0.01
):
    def rows(means):  # two identical trials
        return [list(means), list(means)]

    def population(means):
        return {
            "K_diag": rows(means),
            "K_diag_true": rows(means),
            "K_error_mean": error,
        }

    return {
        "cases": {
            "open_loop": {
                "T": T,
                "p": p,
                "T_true": T_true,
                "healthy": population(healthy_means),
                "damaged": population(damaged_means),
            }
        }
    }


def test_detection_needs_p_below_significance_and_a_stiffness_loss():
    document = _document(T=[0.5, -5.0, 5.0], p=[0.6, 1e-4, 1e-4], T_true=[0.0, None, None])
    outcome = campaign_detections(document, 0.01)["open_loop"]
    assert outcome["detected"] == [False, False, True]  # K22: significant, but an increase
    assert outcome["T_true"][1] == math.inf and outcome["T_true"][0] == 0.0


def test_point_summary_rates_intervals_and_moments():
    significance = 0.01
    outcomes = [
        campaign_detections(
            _document([0.5, 1.0, T3], [0.5, 0.3, p3], [0.0, None, 4.0]), significance
        )
        for T3, p3 in ((5.0, 1e-4), (6.0, 1e-5), (1.0, 0.3), (7.0, 1e-6))
    ]
    summary = point_summary(
        {"damage.fraction": 0.01}, outcomes + ["no design trial could be identified"], significance
    )
    assert (summary["repeats"], summary["failed"]) == (4, 1)
    result = summary["cases"]["open_loop"]
    assert result["detection_rate"] == [0.0, 0.0, 0.75]
    assert result["detection_ci"][2] == pytest.approx(list(wilson_interval(3, 4)))
    assert result["T_mean"] == pytest.approx([0.5, 1.0, 4.75])
    assert result["T_std"][2] == pytest.approx(np.std([5.0, 6.0, 1.0, 7.0], ddof=1))
    assert result["T_true_mean"] == [0.0, None, 4.0]  # None: infinite
    assert result["K_error_mean"] == pytest.approx(0.01)


def test_wilson_interval_holds_a_rate_of_0_or_1_exactly():
    """statsmodels alone leaves 0 and 1 a few ulps outside their own intervals (n = 7, 12, ...)."""
    for trials in range(1, 200):
        assert wilson_interval(0, trials)[0] == 0.0
        assert wilson_interval(trials, trials)[1] == 1.0
