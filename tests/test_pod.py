"""``sma-rig pod``: a small POD study run for real, read back, resumed, and bad files refused."""

import csv
import json

import numpy as np
import pytest

from sma_nodes.campaign.pod import run_pod
from sma_nodes.cli import main
from sma_nodes.core.statistics.hitmiss import t_test_effect, t_test_pod
from sma_nodes.core.studies.pod import analyse, auto_fractions, pod_from_dict
from sma_nodes.core.support.errors import SmaError
from sma_nodes.report.pod import write_pod_report

GRIDS = {"open_loop": [0.0, 0.01, 0.02, 0.04], "full_state": [0.0, 0.002, 0.004, 0.008]}
SMALL = {
    "structure": {"scatter": "fixed"},
    "trial": {"samples": 1000, "trials": 4, "seed": 11},
    "control": {"cases": ["open_loop", "full_state"]},
    "pod": {"fractions": GRIDS, "repeats": 3, "bootstrap": 50},
}
# fraction 0 is in both grids: one campaign per repeat runs both loops
CAMPAIGNS = 3 * (1 + 3 + 3)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("pod")
    document = run_pod(pod_from_dict(SMALL), out, jobs=2)
    assert document["run"] == {"computed": CAMPAIGNS, "loaded": 0}
    return out, document


def _csv_rows(out):
    with (out / "hitmiss.csv").open() as f:
        return list(csv.DictReader(f))


def test_a_campaign_runs_only_the_loops_whose_grid_holds_its_fraction():
    pod = pod_from_dict(SMALL)
    campaigns = pod.campaigns(pod.grids())
    assert len(campaigns) == CAMPAIGNS
    assert {c[2] for c in campaigns if c[0] == 0.0} == {("open_loop", "full_state")}
    assert {c[2] for c in campaigns if c[0] == 0.01} == {("open_loop",)}
    config = pod.campaign_config(0.004, 2, ("full_state",))
    assert (config.damage.fraction, config.control.cases) == (0.004, ("full_state",))


def test_hitmiss_csv_holds_every_campaign_case_and_element(study):
    out, document = study
    rows = _csv_rows(out)
    assert list(rows[0]) == ["case", "element", "fraction", "repeat", "seed", "hit", "T", "p"]
    assert len(rows) == 3 * (
        2 * 3 + 3 * 3 + 3 * 3
    )  # repeats x (zero: 2 loops, 3 + 3 fractions) x 3
    # one seed per campaign: shared by its loops, never by two fractions or two repeats
    seeds = {}
    for r in rows:
        seeds.setdefault((r["fraction"], r["repeat"]), set()).add(r["seed"])
    assert all(len(s) == 1 for s in seeds.values())
    assert len({next(iter(s)) for s in seeds.values()}) == len(seeds)
    # the fits count what the CSV holds (flawed campaigns only)
    for case, fits in json.loads((out / "pod.json").read_text())["cases"].items():
        for element, fit in fits.items():
            mine = [
                r
                for r in rows
                if r["case"] == case and r["element"] == element and float(r["fraction"]) > 0
            ]
            assert (fit["n"], fit["hits"]) == (len(mine), sum(r["hit"] == "1" for r in mine))
            assert fit["exists"] or fit["why"]


def test_false_calls_count_the_unchanged_elements_and_every_zero_fraction(study):
    out, document = study
    rows = _csv_rows(out)
    for case, calls in document["false_calls"].items():
        chances = [
            r
            for r in rows
            if r["case"] == case and (float(r["fraction"]) == 0 or r["element"] == "K11")
        ]
        assert (calls["n"], calls["k"]) == (len(chances), sum(r["hit"] == "1" for r in chances))
        assert 0 < calls["upper50"] < calls["upper95"] <= 1


def test_full_state_finds_smaller_losses_than_open_loop(study):
    _, document = study
    # full-state SMA's grid is five times finer than open loop's, yet it hits K33 as often
    opened, closed = (document["cases"][c]["K33"] for c in ("open_loop", "full_state"))
    assert closed["hits"] / closed["n"] >= opened["hits"] / opened["n"]
    assert set(document["gain"]) == {"full_state"}


def test_a_rerun_resumes_and_writes_the_same_analysis(study):
    out, document = study
    again = run_pod(pod_from_dict(SMALL), out, jobs=1)
    assert again["run"] == {"computed": 0, "loaded": CAMPAIGNS}
    assert json.loads((out / "pod.json").read_text())["cases"] == json.loads(
        json.dumps(document["cases"])
    )


def test_the_report_has_curves_tables_and_a_headline(study, tmp_path):
    out, document = study
    files = write_pod_report(json.loads((out / "pod.json").read_text()), document["rows"], tmp_path)
    text = files["report"].read_text()
    assert "a90/95 of a spring-3 stiffness loss (element K33" in text
    assert "| Full-state SMA | K33 |" in text and "## False calls" in text
    assert files["pod_curves"].stat().st_size > 10_000


def test_auto_fractions_place_the_grid_around_the_t_tests_a50():
    effect = t_test_effect(0.5, 18, 0.01)
    fractions = auto_fractions(2 * effect, 0.004, 18, 0.01)  # T twice a50's: a50 = 0.2 %
    assert fractions[0] == 0.0 and len(fractions) == 10
    assert fractions[1] == pytest.approx(0.001, rel=1e-3)
    assert fractions[-1] == pytest.approx(0.004, rel=1e-3)
    with pytest.raises(SmaError, match="T = -1.2, which places no grid"):
        auto_fractions(-1.2, 0.004, 18, 0.01)


@pytest.mark.parametrize(
    "pod, message",
    [
        ("{fractions: []}", "pod.fractions: expected a non-empty list of damage fractions, got []"),
        ("{fractions: [0.0, -0.01]}", "pod.fractions: must be >= 0, got -0.01"),
        ("{fractions: [0.0, 1.0]}", "pod.fractions: must be < 1, got 1.0"),
        ("{fractions: {open_loop: [0.0, 1.5]}}", "pod.fractions: open_loop: must be < 1, got 1.5"),
        ("{fractions: [0.01], repeats: 0}", "pod.repeats: must be >= 1, got 0"),
        (
            "{fractions: {position: [0.01]}}",
            "pod.fractions: position: not a case the base config runs "
            "(control.cases: open_loop, full_state)",
        ),
        (
            "{fractions: [0.01], link: logistic}",
            "pod.link: expected one of logit, probit, cloglog, auto, got 'logistic'",
        ),
        ("{repeats: 3}", "pod.fractions: missing"),
        (
            "{fractions: [0.01], lengths: {trial.seed: [1, 2]}}",
            "pod.lengths: expected one of trial.samples, trial.trials, got 'trial.seed'",
        ),
        (
            "{fractions: [0.01], lengths: {trial.samples: [50, 2000]}}",
            "pod.lengths: trial.samples = 50: 50 is too few for observer order",
        ),
    ],
)
def test_bad_pod_files_exit_2_with_one_line_before_any_work(tmp_path, capsys, pod, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"control: {{cases: [open_loop, full_state]}}\npod: {pod}\n")
    out = tmp_path / "out"
    assert main(["pod", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sma-rig: error: {path}: ") and message in err[0], (
        err
    )
    assert not out.exists()


def test_analysis_recovers_a_known_t_test_pod():
    """Hits drawn from the t test's own POD: the fit and the model check agree with it."""
    slope, std, trials = 10.0, 0.02, [10, 10]
    scale = std * np.sqrt(1 / 10 + 1 / 10)
    true_a90 = t_test_effect(0.9, 18, 0.01) * scale / slope
    fractions = np.linspace(0.25, 2.5, 10) * true_a90 / 1.6
    rng = np.random.default_rng(5)
    rows = []
    for f in [0.0, *fractions]:
        for r in range(30):
            hit = rng.random() < t_test_pod(slope * f / scale, 18, 0.01)
            for element in range(3):
                rows.append(
                    {
                        "case": "open_loop",
                        "element": element,
                        "fraction": float(f),
                        "repeat": r,
                        "seed": r,
                        "hit": bool(hit) if element == 2 else False,
                        "T": 0.0,
                        "p": 0.5,
                        "difference": slope * f if element == 2 else 0.0,
                        "std": std,
                        "trials": trials,
                    }
                )
    pod = pod_from_dict({**SMALL, "pod": {"fractions": [0.0, 0.01]}})
    result = analyse(rows, pod)
    fit = result["cases"]["open_loop"]["K33"]
    assert fit["exists"] and fit["n"] == 300
    assert fit["a90"] == pytest.approx(true_a90, rel=0.15)
    assert fit["a90_95"] >= fit["a90"]
    model = fit["model"]
    assert (model["slope"], model["std"]) == pytest.approx((slope, std))
    assert model["a90"] == pytest.approx(true_a90, rel=1e-9)
    assert model["max_difference"] < 0.1
    # K11 and every element at fraction 0 are the false-call chances: none flagged here
    assert result["false_calls"]["open_loop"]["k"] == 0
    assert result["false_calls"]["open_loop"]["n"] == 300 + 3 * 30


def test_the_example_pod_file_is_valid():
    from pathlib import Path

    from sma_nodes.core.studies.pod import load_pod

    example = Path(__file__).parents[1] / "sma_nodes" / "sma_nodes" / "config" / "pod_example.yaml"
    pod = load_pod(example)
    assert pod.settings.fractions == "auto" and pod.cases == ("open_loop", "full_state", "position")
    assert pod.base.structure.scatter == "fixed"


@pytest.mark.parametrize(
    "name, scatter", [("fixed_grid", "fixed"), ("per_trial_grid", "per_trial")]
)
def test_the_study_configs_behind_the_readme_table_are_valid(repo_root, name, scatter):
    from sma_nodes.core.studies.pod import load_pod

    pod = load_pod(repo_root / "docs" / "pod" / f"{name}.yaml")
    assert pod.cases == ("open_loop", "full_state", "position") and pod.settings.repeats == 10
    assert pod.base.structure.scatter == scatter and pod.base.trial.samples == 2000


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "pod.yaml"
    path.write_text("trial: {samples: 800, trials: 3}\npod: {fractions: [0.0, 0.01], repeats: 1}\n")
    out = tmp_path / "out"
    assert (
        main(["pod", "--config", str(path), "--out", str(out), "--scheduler", "nowhere://x"]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sma-rig: error: cannot reach the Dask scheduler at nowhere://x"), err
    assert not (out / "pod.json").exists()


def test_length_of_test_figure_when_no_length_reaches_an_a90_95(tmp_path):
    """A short study (no a90/95 at any length) still gets its figure: the target line alone."""
    from matplotlib.image import imread

    from sma_nodes.report.pod import length_of_test_figure
    from sma_nodes.report.style import save_figure

    lengths = {"key": "trial.samples", "values": [1000, 2000], "element": "K33"}
    lengths["cases"] = {"open_loop": {"a90_95": [None, None]}}
    path = save_figure(length_of_test_figure({"lengths": lengths}), tmp_path / "l.png")
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100
    assert (image[..., :3] < 0.9).any()  # something is drawn on the white
