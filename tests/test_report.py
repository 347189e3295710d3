"""The campaign report: figures, report.md and its verdict, on real (small) campaigns.

Two small campaigns run once for the module: per-trial scatter and one fixed
structure (T_true infinite). The damage is a 5 % loss of spring 3, large
enough to be unambiguous with 4 + 4 trials; the SMA target is 20 % of K so
that the damaged closed loop keeps a positive K33 (at 5 % the loss of spring 3
would equal the whole assigned K33).
"""

import json
import re

import matplotlib.image
import numpy as np
import pytest
from scipy import stats
from scipy.linalg import eigh

from sma_nodes.core.dynamics.steppers import run_steppers
from sma_nodes.core.dynamics.structure import chain_structure
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.era_example import era_example_from_config
from sma_nodes.core.experiment.offline_campaign import run_campaign
from sma_nodes.core.experiment.results import TrialResult, compare_populations, population_summary
from sma_nodes.core.experiment.trial_setup import (
    identification_settings,
    make_controller,
    make_plant,
    noise_levels,
)
from sma_nodes.core.identification.stabilization import era_example_from_record
from sma_nodes.core.statistics.detection import spring_signature
from sma_nodes.report.markdown import write_report
from sma_nodes.report.table import results_table
from sma_nodes.report.verdict import case_findings, locate_damage, verdict_markdown

SMALL = {
    "trial": {"samples": 1500, "trials": 4},
    "damage": {"spring": 3, "fraction": 0.05},
    "control": {"target_stiffness_fraction": 0.2},
}
FIGURES = ("k_diag_open_loop", "k_diag_full_state", "k_diag_position", "t_statistics")


@pytest.fixture(scope="module")
def small_config():
    return CampaignConfig().replace(**SMALL)


@pytest.fixture(scope="module")
def scatter_document(small_config):
    return run_campaign(small_config)


@pytest.fixture(scope="module")
def fixed_document(small_config):
    return run_campaign(small_config.replace(structure={"scatter": "fixed"}))


@pytest.fixture(scope="module")
def scatter_report(scatter_document, small_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "nested" / "scatter"  # created by write_report
    example = era_example_from_config(small_config)
    return write_report(scatter_document, out, era_example=example)


@pytest.fixture(scope="module")
def fixed_report(fixed_document, tmp_path_factory):
    return write_report(fixed_document, tmp_path_factory.mktemp("fixed"))


def _verdict(report_path) -> str:
    text = report_path.read_text()
    start = text.index("## Verdict")
    end = text.index("\n## ", start + 1)
    return text[start:end]


def _assert_real_image(path):
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[2] in (3, 4), (path, image.shape)
    height, width = image.shape[:2]
    assert width >= 600 and height >= 300, (path, image.shape)
    rgb = image[..., :3]
    assert rgb.std() > 0.02, f"{path} is (nearly) a single flat colour"
    colours = np.unique((rgb[::4, ::4] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 20, f"{path} has only {len(colours)} colours"


# --------------------------------------------------------------------------- files


def test_write_report_returns_the_files_it_wrote(scatter_report, fixed_report):
    for files, era in ((scatter_report, True), (fixed_report, False)):
        expected = set(FIGURES) | {"report"} | ({"era_stabilization"} if era else set())
        assert set(files) == expected
        assert all(path.is_file() and path.stat().st_size > 0 for path in files.values())
        assert files["report"].name == "report.md"
    # without a record there is no stabilization diagram
    assert not (fixed_report["report"].parent / "era_stabilization.png").exists()


@pytest.mark.parametrize("which", ["scatter", "fixed"])
def test_every_png_is_a_real_image(which, scatter_report, fixed_report):
    files = scatter_report if which == "scatter" else fixed_report
    pngs = [path for path in files.values() if path.suffix == ".png"]
    assert len(pngs) == (5 if which == "scatter" else 4)
    for path in pngs:
        _assert_real_image(path)


@pytest.mark.parametrize("which", ["scatter", "fixed"])
def test_report_links_resolve_and_embed_every_figure(which, scatter_report, fixed_report):
    files = scatter_report if which == "scatter" else fixed_report
    report = files["report"]
    text = report.read_text()
    assert "## Verdict" in text and "## Design" in text and "## Identification quality" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links, "no embedded figure"
    for link in links:
        assert not link.startswith("/"), f"absolute link {link}"
        assert (report.parent / link).is_file(), f"dangling link {link}"
    embedded = {report.parent / link for link in links}
    assert embedded == {path for path in files.values() if path.suffix == ".png"}


def test_report_numbers_come_from_the_document(scatter_document, scatter_report):
    text = scatter_report["report"].read_text()
    result = scatter_document["cases"]["full_state"]
    healthy = np.asarray(result["healthy"]["K_diag"])
    assert f"{healthy[:, 2].mean():.4f} ({healthy[:, 2].std(ddof=1):.4f})" in text
    assert f"{result['T'][2]:.2f}" in text
    achieved = scatter_document["design"]["achieved"]["full_state"]
    assert f"{achieved['spectral_radius']:.4f}" in text
    assert f"{achieved['stiffness_error']:.2e}" in text


# --------------------------------------------------------------------------- verdict


def test_verdict_detects_and_locates_the_spring_3_loss(scatter_document, scatter_report):
    verdict = _verdict(scatter_report["report"])
    assert "K33" in verdict
    assert "points to spring 3" in verdict
    assert "matches the injected damage" in verdict
    for case in scatter_document["cases"]:
        findings = case_findings(scatter_document, case)
        assert findings["detected"] == [1, 2], (case, findings["elements"])
        assert findings["location"] == {**findings["location"], "springs": [3], "exact": True}
    # per-trial scatter: T stays near T_true, capped by the structures
    assert "capped by the structural scatter" in verdict


def test_fixed_structure_verdict_blames_identification_error(fixed_document, fixed_report):
    assert None in fixed_document["cases"]["open_loop"]["T_true"]  # infinite: no scatter
    verdict = _verdict(fixed_report["report"])
    assert "points to spring 3" in verdict
    assert "identification error alone" in verdict
    assert "Open loop versus closed loop" in verdict
    # SMA buys sensitivity against identification error: closed-loop T above open loop on K33
    assert (
        fixed_document["cases"]["full_state"]["T"][2] > fixed_document["cases"]["open_loop"]["T"][2]
    )
    assert re.search(r"K33 T = [\d.]+ vs [\d.]+ \(x(\d+\.\d+)\)", verdict)


def test_verdict_without_detection_says_so(scatter_document):
    document = json.loads(json.dumps(scatter_document))
    for result in document["cases"].values():
        result["p"] = [0.5] * len(result["p"])
    verdict = verdict_markdown(document)
    assert "No damage is detected" in verdict
    assert "points to spring" not in verdict


def test_spring_signatures_of_the_grounded_chain():
    assert spring_signature(1, 3) == (0,)
    assert spring_signature(2, 3) == (0, 1)
    assert spring_signature(3, 3) == (1, 2)
    with pytest.raises(ValueError):
        spring_signature(4, 3)


@pytest.mark.parametrize(
    "changed, springs, exact",
    [
        ([1, 2], [3], True),  # K22 and K33, not K11: spring 3
        ([0, 1], [2], True),
        ([0], [1], True),  # K11 alone: the grounded spring
        ([2], [3], False),  # only K33: spring 3 would lower K22 too, ambiguous
        ([1], [2, 3], False),
        ([0, 1, 2], [1, 2, 3], False),
        ([], [], False),
    ],
)
def test_locate_damage(changed, springs, exact):
    location = locate_damage(changed, 3)
    assert location["springs"] == springs
    assert location["exact"] is exact
    if changed and not exact:
        assert "ambiguous" in location["text"]
    if exact:
        assert f"points to spring {springs[0]}" in location["text"]


# --------------------------------------------------------------------------- ERA example


@pytest.fixture(scope="module")
def era_example():
    config = CampaignConfig().replace(structure={"scatter": "fixed"}, trial={"samples": 3000})
    noise = noise_levels(config, "open_loop", None)
    _, plant = make_plant(config, "healthy", 0, *noise)
    record = run_steppers(
        plant, make_controller(config, "open_loop", None, "healthy", 0), config.trial.samples
    )
    return era_example_from_record(
        record.excitation, record.displacements, config.dt, identification_settings(config)
    )


def _true_frequencies():
    paper = chain_structure(1.0, 10.0, 0.0, 0.05, dofs=3)
    return np.sqrt(eigh(paper.K, paper.M, eigvals_only=True)) / (2 * np.pi)


def test_era_example_is_json_serializable(era_example):
    again = json.loads(json.dumps(era_example))
    assert again == era_example
    assert era_example["true_order"] == 6
    assert {int(k) for k in era_example["orders"]} == set(range(6, 31))  # up to p q = 30
    for key, modes in era_example["orders"].items():
        assert len(modes) == len(era_example["matched"][key])
    s = np.asarray(era_example["singular_values"])
    assert np.all(np.diff(s) <= 0)
    assert s[5] / s[6] > 10  # the minimal order stands out


def test_era_example_structural_modes_are_stable_columns(era_example):
    truth = _true_frequencies()
    assert np.allclose(truth, [0.2240, 0.6276, 0.9069], atol=1e-3)
    stable_hits = np.zeros(truth.size)
    orders = sorted(int(k) for k in era_example["orders"])
    unstable = 0
    for n in orders:
        s = np.array([complex(a, b) for a, b in era_example["orders"][str(n)]])
        f = np.abs(s) / (2 * np.pi)
        matched = np.asarray(era_example["matched"][str(n)])
        unstable += int((~matched).sum())
        for k, target in enumerate(truth):
            close = np.abs(f - target) / target < 0.02
            assert close.any(), f"order {n} has no mode within 2 % of {target:.4f} Hz: {np.sort(f)}"
            stable_hits[k] += bool((close & matched).any())
    assert np.all(stable_hits >= 0.9 * len(orders)), stable_hits  # vertical stable columns
    assert unstable > 0  # and scattered noise modes around them
    order6 = era_example["orders"]["6"]
    assert len(order6) == 3 and all(era_example["matched"]["6"])


def test_report_says_what_k11_does_under_each_cbsi_variant(scatter_document, scatter_report):
    from sma_nodes.report.style import case_label

    text = scatter_report["report"].read_text()
    start = text.index("## K11 under each CBSI variant")
    section = text[start : text.index("\n## ", start + 1)]
    assert "Open loop" not in section
    for case in ("full_state", "position"):
        result = scatter_document["cases"][case]
        assert set(result["cbsi_variants"]) == {"general", "normal_mode"}
        assert result["cbsi_variants"]["general"]["T"] == result["T"]  # the campaign's own variant
        line = next(
            row for row in section.splitlines() if row.startswith(f"- **{case_label(case)}**")
        )
        said = {
            match["name"]: (match["does"], float(match["T"]))
            for match in re.finditer(
                r"(?P<name>\w+)(?: \(used\))?: K11 (?P<does>changes significantly|is unchanged) "
                r"\(T = (?P<T>-?[\d.]+),",
                line,
            )
        }
        assert set(said) == set(result["cbsi_variants"]) and "general (used)" in line
        for name, (does, T) in said.items():
            # the oracle: Student's two-sample t-test on the per-trial K11, by scipy
            healthy, damaged = (
                np.asarray(result[population]["K_diag_by_cbsi"][name], float)[:, 0]
                for population in ("healthy", "damaged")
            )
            test = stats.ttest_ind(healthy, damaged)
            assert T == pytest.approx(test.statistic, abs=0.005), (case, name)
            significant = test.pvalue < 0.01  # the identifier's significance level
            assert does == ("changes significantly" if significant else "is unchanged"), (
                case,
                name,
            )


def _without_truth(document):
    """``document`` as a rig without ground truth gives it: the same identifications, no K_true."""

    def summary(population):
        return population_summary(
            TrialResult(
                t["trial"],
                t["quality"],
                t["note"],
                *(None if t[n] is None else np.asarray(t[n]) for n in ("M", "D", "K")),
                None,
                K_diag_by_cbsi=t["K_diag_by_cbsi"],
            )
            for t in population["trials"]
        )

    cases = {}
    for case, result in document["cases"].items():
        healthy, damaged = summary(result["healthy"]), summary(result["damaged"])
        cases[case] = {
            **result,
            "healthy": healthy,
            "damaged": damaged,
            **compare_populations(healthy, damaged),
        }
    design = {**document["design"], "population": summary(document["design"]["population"])}
    return {**document, "design": design, "cases": cases}


def test_a_report_without_ground_truth_says_n_a_and_once_why(scatter_document, tmp_path):
    document = _without_truth(scatter_document)
    for result in document["cases"].values():
        assert result["T_true"] == [None] * 3 and result["healthy"]["K_diag_true"] is None
    files = write_report(json.loads(json.dumps(document)), tmp_path)
    text = files["report"].read_text()
    assert text.count("no ground truth from this rig") == 1
    table = [line for line in text.splitlines() if line.startswith("| ") and " K33 | " in line]
    assert len(table) == 3
    for line in table:
        cells = [c.strip() for c in line.split("|")]
        assert cells[7] == "n/a", line  # T_true
        assert re.fullmatch(r"-?\d+\.\d\d", cells[6]), line  # T, from the identified K
    quality = [line for line in text.splitlines() if "| healthy |" in line or "design |" in line]
    assert len(quality) == 4 and all(line.endswith("| n/a |") for line in quality)  # K error
    assert "T_true = inf" not in text and "T_true = n/a" in text
    printed = results_table(document).splitlines()[1:]
    assert len(printed) == 9 and all(line.split().count("n/a") == 1 for line in printed)
    # the identified statistics are those of the run with truth
    for case, result in document["cases"].items():
        assert result["T"] == scatter_document["cases"][case]["T"]
    for path in files.values():
        if path.suffix == ".png":
            _assert_real_image(path)
