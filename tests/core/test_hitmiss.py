"""Hit/miss POD against MIL-HDBK-1823A's published Example 3 and a known simulated curve."""

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sma_nodes.core.statistics.hitmiss import (
    false_calls,
    fit_hit_miss,
    lr_band,
    t_test_effect,
    t_test_pod,
)
from sma_nodes.core.statistics.pooled_t import pooled_t

HANDBOOK = Path(__file__).parent / "data" / "mil_hdbk_1823a_example3.csv"


@pytest.fixture(scope="module")
def example3():
    with HANDBOOK.open() as f:
        rows = list(csv.DictReader(f))
    return (
        np.array([float(r["length.inch"]) for r in rows]),
        np.array([r["hit.miss"] == "1" for r in rows]),
    )


def test_handbook_example_3_to_four_digits(example3):
    sizes, hits = example3
    fit = fit_hit_miss(sizes, hits, link="logit", scale="linear")
    b0, b1 = fit.params
    # FIGURE G-32 of MIL-HDBK-1823A: mu, sigma, a90, a90/95
    assert round(fit.a50, 4) == 0.1156
    assert round(1 / b1, 6) == 0.025147
    assert round(fit.a90, 4) == 0.1709
    assert round(fit.a90_95, 4) == 0.1974
    assert fit.exists and fit.why == ""
    assert (fit.n, fit.hits) == (134, 92)
    # the LR lower band of the figure passes through (a90/95, 0.9)
    assert lr_band(sizes, hits, fit, [0.9])[0] == pytest.approx(fit.a90_95, rel=1e-9)
    # the Wald bound and a one-sided chi-squared criterion give the numbers the handbook does not
    assert round(fit.a90_95_wald, 3) == 0.190
    assert round(fit_hit_miss(sizes, hits, "logit", "linear", criterion=2.706).a90_95, 4) == 0.1925


def test_auto_choice_is_the_smallest_deviance(example3):
    sizes, hits = example3
    chosen = fit_hit_miss(sizes, hits)
    for link in ("logit", "probit", "cloglog"):
        for scale in ("linear", "log"):
            assert chosen.deviance <= fit_hit_miss(sizes, hits, link, scale).deviance
    assert chosen.exists


def _coverage(criterion_fits):
    """Share of seeded repeats whose bounds reach the true a90, per bound."""
    mu, sigma = 1.0, 0.25
    true_a90 = mu + sigma * np.log(9)
    sizes = np.repeat(np.linspace(0.5, 1.2, 10), 10)  # 10 fractions x 10 repeats
    rng = np.random.default_rng(20)
    covered = {"lr": [], "wald": [], "lr_2706": []}
    for _ in range(300):
        hits = rng.random(sizes.size) < 1 / (1 + np.exp(-(sizes - mu) / sigma))
        fit = fit_hit_miss(sizes, hits, "logit", "linear")
        if fit.a90_95 is None:  # separated or open: no bound to cover with
            continue
        covered["lr"].append(fit.a90_95 >= true_a90)
        covered["wald"].append(fit.a90_95_wald >= true_a90)
        if criterion_fits:
            other = fit_hit_miss(sizes, hits, "logit", "linear", criterion=2.706)
            covered["lr_2706"].append(other.a90_95 >= true_a90)
    return {k: float(np.mean(v)) for k, v in covered.items() if v}, len(covered["lr"])


def test_lr_bound_covers_the_true_a90():
    coverage, repeats = _coverage(criterion_fits=True)
    assert repeats >= 280
    # A 95 % bound should cover 95 % of the time: the handbook's two-sided 3.841 criterion
    # (nominally 97.5 % one-sided) does (95.9 % here, above the 92 % too); a one-sided
    # 2.706 criterion (93.8 %) and the Wald bound (86.9 %) do not, so a wrong bound fails.
    floor = 0.95
    assert coverage["lr"] >= floor, coverage
    assert coverage["wald"] < floor and coverage["lr_2706"] < floor, coverage


@pytest.mark.parametrize(
    "sizes, hits, why",
    [
        ([1, 2, 3, 4], [1, 1, 1, 1], "every one of the 4 targets was hit"),
        ([1, 2, 3, 4], [0, 0, 0, 0], "none of the 4 targets was hit"),
        ([1, 2, 2, 3], [0, 0, 1, 1], "hits and misses do not overlap"),
        ([1, 1, 2, 2, 3, 3], [0, 1, 0, 1, 0, 1], "POD does not rise with size"),
    ],
)
def test_no_bound_is_one_line_never_a_number(sizes, hits, why):
    fit = fit_hit_miss(sizes, hits, "logit", "linear")
    assert not fit.exists and why in fit.why and "\n" not in fit.why
    assert fit.a90_95 is None
    assert "fewer than the handbook's 60" in fit.warnings[0]


def test_a_bound_that_does_not_close_and_an_a90_beyond_the_grid():
    sizes = np.repeat([0.1, 0.2, 0.3], 20)

    def outcomes(*found):  # hits per size, 20 targets each
        return np.concatenate([np.arange(20) < k for k in found])

    flat = fit_hit_miss(sizes, outcomes(7, 8, 9), "logit", "linear", limit=3.0)
    assert not flat.exists and "does not close below the size limit 3" in flat.why
    beyond = fit_hit_miss(sizes, outcomes(1, 4, 10), "logit", "linear", limit=5.0)
    assert beyond.a90 > 0.3 and not beyond.exists
    assert "beyond the largest size tested (0.3)" in beyond.why


def test_false_calls_clopper_pearson():
    calls = false_calls([True] + [False] * 29, flawed=20)
    assert (calls["k"], calls["n"]) == (1, 30)
    # one-sided exact bounds: the beta quantiles of k + 1, n - k
    assert calls["upper95"] == pytest.approx(stats.beta.ppf(0.95, 2, 29), rel=1e-12)
    assert calls["upper50"] == pytest.approx(stats.beta.ppf(0.5, 2, 29), rel=1e-12)
    assert "fewer than the handbook's 3 per flawed one" in calls["warnings"][0]
    assert false_calls([False] * 60, flawed=20)["upper95"] == pytest.approx(1 - 0.05 ** (1 / 60))


def test_t_test_pod_matches_simulated_pooled_t():
    rng = np.random.default_rng(7)
    trials, effect = 10, 3.0
    # effect in standard errors: mean difference effect * sqrt(2 / trials) with unit spread
    healthy = rng.normal(effect * np.sqrt(2 / trials), 1.0, (trials, 40_000))
    damaged = rng.normal(0.0, 1.0, (trials, 40_000))
    test = pooled_t(healthy, damaged)
    simulated = np.mean((test.p < 0.01) & (test.T > 0))
    assert t_test_pod(effect, 2 * trials - 2, 0.01) == pytest.approx(simulated, abs=0.01)
    assert t_test_pod(0.0, 18, 0.01) == pytest.approx(0.005)
    assert t_test_pod(t_test_effect(0.5, 18, 0.01), 18, 0.01) == pytest.approx(0.5)


def test_a_band_probability_whose_profile_cannot_reproduce_the_fit_has_no_bound():
    # a layout study's K22 (docs/pod/layout_study.yaml): near separation, the cloglog profile
    # through the fitted point at p = 0.01 does not converge back to the fit, so no bound is
    # bracketed there; the band says NaN instead of stopping the report
    with (Path(__file__).parent / "data" / "lr_band_no_bracket.csv").open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    sizes = np.array([float(r["fraction"]) for r in rows])
    hits = np.array([r["hit"] == "1" for r in rows])
    fit = fit_hit_miss(sizes, hits, "cloglog", "linear", limit=1.0)
    band = lr_band(sizes, hits, fit, [0.01, 0.5, 0.9], limit=1.0)
    assert np.isnan(band[0])
    assert fit.a50 < band[1] < band[2]
    assert band[2] == pytest.approx(fit.a90_95, rel=1e-6)


def test_a_fit_whose_bound_overflows_gives_no_number_not_an_error():
    # a 5-DOF pilot's K22: POD hardly rises with size, so on the log scale the Wald bound's
    # exponent is beyond a float (the study's analysis stopped there)
    with (Path(__file__).parent / "data" / "hitmiss_flat.csv").open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    sizes = np.array([float(r["fraction"]) for r in rows])
    hits = np.array([r["hit"] == "1" for r in rows])
    fit = fit_hit_miss(sizes, hits, "probit", "log", limit=1.0)
    assert fit.params[1] < 0.1  # the flat slope
    assert fit.a90_95_wald is None and fit.a90_95 is None
    assert not fit.exists and "beyond the size limit 1" in fit.why
