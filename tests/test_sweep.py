"""``sma-rig sweep``: small sweeps run for real, resumed, on Dask, and from bad files."""

import json

import pytest

from sma_nodes.campaign.sweep import run_sweep
from sma_nodes.cli import main
from sma_nodes.core.studies.sweep import sweep_from_dict
from sma_nodes.report.sweep import write_sweep_report

from .agreement import assert_clear_of_threshold, assert_documents_agree

FRACTIONS = [0.0, 0.003, 0.01]
SMALL = {
    "structure": {"scatter": "fixed"},
    "trial": {"samples": 800, "trials": 3, "seed": 7},
    "control": {"cases": ["open_loop", "full_state"]},
    "sweep": {"grid": {"damage.fraction": FRACTIONS}, "repeats": 3, "significance": 0.01},
}
CAMPAIGNS = len(FRACTIONS) * 3


@pytest.fixture(scope="module")
def pool_run(tmp_path_factory):
    """The small sweep on two local processes: (directory, sweep.json as written)."""
    out = tmp_path_factory.mktemp("pool")
    document = run_sweep(sweep_from_dict(SMALL), out, jobs=2)
    assert document["run"] == {"computed": CAMPAIGNS, "loaded": 0}
    return out, json.loads((out / "sweep.json").read_text())


def _assert_detections_are_clear(out):
    """The reference campaigns' p values are clear of the significance, so the detection counts
    of a run in other processes must come out the same (docs/reproducibility.md)."""
    for path in sorted((out / "campaigns").glob("*.json")):
        for case, result in json.loads(path.read_text())["document"]["cases"].items():
            assert_clear_of_threshold(result["p"], SMALL["sweep"]["significance"], f"{path} {case}")


def _points(document):
    return {point["settings"]["damage.fraction"]: point for point in document["points"]}


#: 95 % Wilson intervals of k detections in 3 repeats (scipy.stats.binomtest agrees to 1e-4).
WILSON_OF_3 = {0: (0.0, 0.5615), 1: (0.0615, 0.7923), 2: (0.2077, 0.9385), 3: (0.4385, 1.0)}


def test_detection_rates_are_proportions_with_their_intervals(pool_run):
    for point in pool_run[1]["points"]:
        assert point["repeats"] == 3 and point["failed"] == 0
        for result in point["cases"].values():
            for rate, interval in zip(result["detection_rate"], result["detection_ci"]):
                detections = round(rate * 3)
                assert rate == pytest.approx(detections / 3, abs=1e-12)
                assert interval == pytest.approx(WILSON_OF_3[detections], abs=5e-5)


def test_detection_does_not_fall_with_damage_size(pool_run):
    points = _points(pool_run[1])
    for smaller, larger in zip(FRACTIONS, FRACTIONS[1:]):
        for case, result in points[larger]["cases"].items():
            before = points[smaller]["cases"][case]["detection_rate"]
            for rate_before, (_, high) in zip(before, result["detection_ci"]):
                assert high >= rate_before, (case, smaller, larger)


def test_no_false_alarms_beyond_the_interval_without_damage(pool_run):
    significance = pool_run[1]["sweep"]["significance"]
    for case, result in _points(pool_run[1])[0.0]["cases"].items():
        for low, _ in result["detection_ci"]:
            assert low <= significance, case


def test_full_state_detects_a_small_damage_on_k33_more_often_than_open_loop(pool_run):
    cases = _points(pool_run[1])[0.003]["cases"]
    open_rate = cases["open_loop"]["detection_rate"][2]
    assert open_rate < 0.5
    assert cases["full_state"]["detection_rate"][2] > open_rate


def test_an_interrupted_sweep_resumes_without_redoing_a_campaign(tmp_path, pool_run):
    finished = []

    def interrupt_after_two(done, total, computed, remaining, settings, repeat):
        finished.append(computed)
        if computed == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep_from_dict(SMALL), tmp_path, jobs=2, progress=interrupt_after_two)
    stored = sorted((tmp_path / "campaigns").glob("*.json"))
    assert len(stored) == 2 and not (tmp_path / "sweep.json").exists()
    before = {path: path.stat().st_mtime_ns for path in stored}
    document = run_sweep(sweep_from_dict(SMALL), tmp_path, jobs=1)
    assert document["run"] == {"computed": CAMPAIGNS - 2, "loaded": 2}
    assert {path: path.stat().st_mtime_ns for path in stored} == before
    # one process resumed what two others began: the numbers agree to docs/reproducibility.md
    _assert_detections_are_clear(pool_run[0])
    assert_documents_agree(json.loads((tmp_path / "sweep.json").read_text()), pool_run[1])
    again = run_sweep(sweep_from_dict(SMALL), tmp_path, jobs=2)
    assert again["run"] == {"computed": 0, "loaded": CAMPAIGNS}


def test_dask_local_cluster_gives_the_process_pool_numbers(tmp_path, pool_run):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        document = run_sweep(sweep_from_dict(SMALL), tmp_path, scheduler=cluster.scheduler_address)
    assert document["run"]["computed"] == CAMPAIGNS
    _assert_detections_are_clear(pool_run[0])
    assert_documents_agree(json.loads((tmp_path / "sweep.json").read_text()), pool_run[1])


def test_the_report_has_curves_heat_map_and_a_verdict(tmp_path, pool_run):
    files = write_sweep_report(pool_run[1], tmp_path)
    assert {"detection_damage.fraction", "gain_heatmap", "report"} <= set(files)
    for key in ("detection_damage.fraction", "gain_heatmap"):
        assert files[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = files["report"].read_text()
    assert "## Verdict" in text and "| damage.fraction = 0.003 | open_loop (3) |" in text
    assert "identification-limited" in text  # a fixed structure: T_true is infinite


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "sweep: {grid: {damage.fraction: [0.0, 2.0]}}\n",
            "damage.fraction = 2.0: damage.fraction: must be < 1, got 2.0",
        ),
        (
            "sweep: {grid: {damage.fractoin: [0.01]}}\n",
            "damage.fractoin = 0.01: damage.fractoin: unknown key",
        ),
        ("sweep: {grid: {}}\n", "sweep.grid: expected a non-empty mapping"),
        (
            "sweep: {grid: {damage.fraction: [0.01]}, repeats: 0}\n",
            "sweep.repeats: must be >= 1, got 0",
        ),
        (
            "sweep: {grid: {trial.seed: [" + ", ".join(map(str, range(1300))) + "]}}\n",
            "pass --force",
        ),
        ("trial: {samples: 800}\n", "a sweep file needs a sweep: section"),
    ],
)
def test_bad_sweep_files_exit_2_with_one_line_before_any_work(tmp_path, capsys, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sma-rig: error: {path}: ") and message in err[0], (
        err
    )
    assert not out.exists()


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "sweep.yaml"
    path.write_text(
        "trial: {samples: 800, trials: 3}\nsweep: {grid: {damage.fraction: [0.01]}, repeats: 1}\n"
    )
    assert (
        main(
            [
                "sweep",
                "--config",
                str(path),
                "--out",
                str(tmp_path / "out"),
                "--scheduler",
                "nowhere://x",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sma-rig: error: cannot reach the Dask scheduler at nowhere://x"), err


def test_the_report_handles_three_grid_keys_with_list_and_text_values(tmp_path):
    import numpy as np

    from sma_nodes.core.studies.sweep import point_summary

    grid = {
        "damage.fraction": [0.0, 0.01],
        "identification.cbsi": ["general", "normal_mode"],
        "structure.stiffness": [10.0, [10.0, 10.0, 12.0]],
    }
    sweep = sweep_from_dict(
        {"trial": {"samples": 800, "trials": 3}, "sweep": {"grid": grid, "repeats": 2}}
    )
    points = []
    for point in sweep.points:
        hit = point["damage.fraction"] > 0

        def outcome(boost, hit=hit):
            return {
                "detected": [False, hit and boost, hit],
                "T": np.array([0.1, 2.0 + boost, 5.0]),
                "T_true": np.array([0.0, np.inf, np.inf]),
                "K_error": 0.01,
            }

        outcomes = [{"open_loop": outcome(False), "full_state": outcome(True)}] * 2
        points.append(point_summary(point, outcomes, 0.01))
    config = sweep.base.replace(control={"cases": ["open_loop", "full_state"]}).to_dict()
    document = {
        "config": config,
        "sweep": sweep.to_dict(),
        "points": points,
    }
    files = write_sweep_report(document, tmp_path)
    assert set(files) == {"detection_damage.fraction", "gain_heatmap", "report"}
    text = files["report"].read_text()
    assert "structure.stiffness = [10.0, 10.0, 12.0]" in text
    assert len(list(tmp_path.glob("*.png"))) == 2


def test_progress_times_each_run_of_campaigns_on_its_own(monkeypatch):
    """A POD's pilot and its main run share one progress line: the ETA of the second is its own."""
    import io
    import itertools

    from sma_nodes.campaign import sweep as runner

    # start; a pilot campaign done at 100 s; the next run's first campaign 10 s later
    clock = itertools.chain([0.0, 100.0, 100.0, 110.0], itertools.repeat(110.0))
    monkeypatch.setattr(runner.time, "monotonic", lambda: next(clock))
    stream = io.StringIO()
    progress = runner.SweepProgress(stream)
    progress(1, 1, 1, 0, {"pilot": 0.01}, 0)
    progress(1, 11, 1, 10, {"damage.fraction": 0.0}, 0)
    lines = stream.getvalue().splitlines()
    assert lines[-1].endswith("ETA 1 min 40 s"), lines  # 10 campaigns of 10 s, not of 110 s
