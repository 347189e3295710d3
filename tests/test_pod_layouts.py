"""``sma-rig pod`` over sensor/actuator layouts: the file, a tiny study run for real, and its report."""

import csv
import json

import pytest

from sma_nodes.campaign.pod import run_pod
from sma_nodes.cli import main
from sma_nodes.core.experiment.config import config_from_dict
from sma_nodes.core.studies.pod import HITMISS_COLUMNS, load_pod, localization, pod_from_dict
from sma_nodes.report.pod import write_pod_report

ACCELEROMETERS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]
SPARSE = [[1, "displacement"], [3, "displacement"]]  # mass 2 unsensed: modal data only
GRID = [0.0, 0.004, 0.016]
REPEATS = 3
BASE = {
    "structure": {"scatter": "fixed"},
    "trial": {"samples": 1000, "trials": 4, "seed": 11},
    "control": {"cases": ["open_loop"]},
}
STUDY = {
    **BASE,
    "pod": {
        "fractions": GRID,
        "repeats": REPEATS,
        "bootstrap": 50,
        "layouts": {
            "today": {},
            "accelerometers": {"sensors.channels": ACCELEROMETERS},
            "sparse": {"sensors.channels": SPARSE},
        },
    },
}
STUDIED = ("today", "accelerometers")
# the grounded chain: a loss of spring 3 lowers K22 and K33, and no other element
SPRING_3_SIGNATURE = {"K22", "K33"}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("pod_layouts")
    document = run_pod(pod_from_dict(STUDY), out, jobs=2)
    assert document["run"] == {"computed": len(STUDIED) * len(GRID) * REPEATS, "loaded": 0}
    with (out / "hitmiss.csv").open() as f:
        rows = list(csv.DictReader(f))
    return out, document, rows


def test_the_rows_carry_their_layout_and_each_campaign_one_seed_in_every_layout(study):
    out, _, rows = study
    assert list(rows[0]) == ["layout", *HITMISS_COLUMNS]
    assert {r["layout"] for r in rows} == set(STUDIED)
    assert len(rows) == len(STUDIED) * len(GRID) * REPEATS * 3  # x 3 elements
    seeds: dict = {}
    for r in rows:
        seeds.setdefault((r["fraction"], r["repeat"]), {}).setdefault(r["layout"], set()).add(
            r["seed"]
        )
    # paired: campaign (fraction, repeat) has the same one seed in both layouts
    assert all(len(set.union(*by.values())) == 1 and len(by) == 2 for by in seeds.values())


def test_a_layout_not_identified_in_full_is_reported_and_left_out_of_the_numbers(study):
    out, document, rows = study
    truth = config_from_dict({**BASE, "sensors": {"channels": SPARSE}}).identifiability
    assert truth.level == "modal"
    excluded = document["excluded"]
    assert list(excluded) == ["sparse"] and excluded["sparse"]["statement"] == truth.statement()
    assert "only modal data" in excluded["sparse"]["statement"]
    assert list(document["layouts"]) == list(STUDIED)
    assert {row["layout"] for row in document["layout_table"]} == set(STUDIED)
    assert not any(r["layout"] == "sparse" for r in rows)
    saved = json.loads((out / "pod.json").read_text())
    assert saved["excluded"]["sparse"]["identifiable"] == "modal"


def test_fits_and_false_calls_count_their_layouts_rows(study):
    _, document, rows = study
    for layout in STUDIED:
        mine = [r for r in rows if r["layout"] == layout]
        result = document["layouts"][layout]
        for element, fit in result["cases"]["open_loop"].items():
            flawed = [r for r in mine if r["element"] == element and float(r["fraction"]) > 0]
            assert (fit["n"], fit["hits"]) == (len(flawed), sum(r["hit"] == "1" for r in flawed))
        chances = [r for r in mine if float(r["fraction"]) == 0 or r["element"] == "K11"]
        calls = result["false_calls"]["open_loop"]
        assert (calls["n"], calls["k"]) == (len(chances), sum(r["hit"] == "1" for r in chances))


def test_localization_counts_the_campaigns_whose_flags_are_the_damaged_springs_signature(study):
    _, document, rows = study
    flagged: dict = {}
    for r in rows:
        if float(r["fraction"]) > 0:
            found = flagged.setdefault((r["layout"], r["fraction"], r["repeat"]), set())
            if r["hit"] == "1":
                found.add(r["element"])
    table = {row["layout"]: row for row in document["layout_table"]}
    for layout in STUDIED:
        mine = [found for (name, *_), found in flagged.items() if name == layout]
        located = sum(found == SPRING_3_SIGNATURE for found in mine)
        result = document["layouts"][layout]["localization"]["open_loop"]
        assert (result["located"], result["campaigns"]) == (located, len(GRID[1:]) * REPEATS)
        assert table[layout]["located"] == [located, len(mine)]
        assert table[layout]["localization"] == pytest.approx(located / len(mine))


def test_a_study_without_layouts_gives_the_rows_of_its_layout_in_a_layout_study(study, tmp_path):
    """Today's layout in the layout study is the plain study: same seeds, same rows, bit for bit;
    and the plain study's files keep their old shape."""
    _, document, _ = study
    plain = run_pod(pod_from_dict({**BASE, "pod": {**STUDY["pod"], "layouts": None}}), tmp_path)
    today = [{k: v for k, v in r.items() if k != "layout"} for r in document["rows"]]
    assert plain["rows"] == [
        r for r, full in zip(today, document["rows"]) if full["layout"] == "today"
    ]
    assert not {"layouts", "excluded", "layout_table"} & set(plain)
    assert "layouts" not in plain["pod"] and set(plain["cases"]) == {"open_loop"}
    with (tmp_path / "hitmiss.csv").open() as f:
        assert next(csv.reader(f)) == list(HITMISS_COLUMNS)
    assert plain["cases"]["open_loop"] == document["layouts"]["today"]["cases"]["open_loop"]


def test_the_report_has_the_layout_table_the_left_out_layout_and_the_bars(study, tmp_path):
    _, document, _ = study
    files = write_pod_report(json.loads(json.dumps(document)), document["rows"], tmp_path)
    text = files["report"].read_text()
    assert "| Layout | Loop | a90 (K33) | a90/95 (K33) | false-call rate | localization |" in text
    assert "| today | Open loop |" in text and "| accelerometers | Open loop |" in text
    assert (
        "- sparse (sensors z1, z3; actuators at DOF 1, 2, 3): left out: identifiable: only" in text
    )
    assert files["layouts"].stat().st_size > 10_000
    assert {p.name for p in tmp_path.glob("pod_curves_*.png")} == {
        "pod_curves_today.png",
        "pod_curves_accelerometers.png",
    }


def test_sma_rig_pod_prints_the_layout_table_and_the_left_out_layout(study, tmp_path, capsys):
    out, document, _ = study
    path = tmp_path / "layouts.yaml"
    path.write_text(json.dumps(STUDY))  # JSON is YAML
    assert main(["pod", "--config", str(path), "--out", str(out)]) == 0  # resumes: no campaign
    captured = capsys.readouterr()
    assert "layout sparse left out: identifiable: only modal data" in captured.err
    assert "| today | Open loop |" in captured.out and "0 campaign(s) run" in captured.out


def test_localization_is_the_damaged_springs_signature_exactly():
    def rows(fraction, repeat, flagged):
        return [
            {"fraction": fraction, "repeat": repeat, "element": i, "hit": i in flagged}
            for i in range(3)
        ]

    campaigns = [
        *rows(0.0, 0, {1, 2}),  # undamaged: not counted
        *rows(0.01, 0, {1, 2}),  # K22 and K33: spring 3, located
        *rows(0.01, 1, {2}),  # K33 alone is no spring's signature
        *rows(0.02, 0, {0}),  # K11 alone locates spring 1, not spring 3
        *rows(0.02, 1, {0, 1, 2}),  # one element too many
        *rows(0.02, 2, {1, 2}),
    ]
    result = localization(campaigns, spring=3, dofs=3)
    assert (result["located"], result["campaigns"], result["rate"]) == (2, 5, 0.4)
    assert result["by_fraction"] == [
        {"fraction": 0.01, "located": 1, "campaigns": 2},
        {"fraction": 0.02, "located": 1, "campaigns": 3},
    ]
    assert localization(rows(0.01, 0, {0}), spring=1, dofs=3)["located"] == 1


def test_per_layout_fractions_give_each_layout_its_grid_and_the_seeds_stay_paired():
    pod = pod_from_dict(
        {
            **BASE,
            "pod": {
                "fractions": {"a": {"open_loop": [0.0, 0.01]}, "b": {"open_loop": [0.0, 0.02]}},
                "layouts": {
                    "a": {},
                    "b": {"sensors.channels": ACCELEROMETERS, "actuators.dofs": [3]},
                },
            },
        }
    )
    assert pod.grids() == {"a": {"open_loop": (0.0, 0.01)}, "b": {"open_loop": (0.0, 0.02)}}
    a, b = pod.at_layout("a"), pod.at_layout("b")
    assert b.base.layout.actuators == (3,) and b.base.layout.has_acceleration
    assert a.base.layout.is_every_mass and b.settings.layouts is None
    seeds = {study.campaign_config(0.0, 1, ("open_loop",)).trial.seed for study in (a, b)}
    assert len(seeds) == 1
    assert pod.to_dict()["layouts"]["b"] == {
        "sensors.channels": ACCELEROMETERS,
        "actuators.dofs": [3],
    }


@pytest.mark.parametrize(
    "extra, message",
    [
        ("layouts: []", "pod.layouts: expected a mapping of layout names to layouts, got []"),
        ("layouts: {tip: [3]}", "pod.layouts: tip: expected a mapping of sensors.channels"),
        (
            "layouts: {tip: {trial.samples: 100}}",
            "pod.layouts: tip: trial.samples: not a layout key; a layout sets sensors.channels "
            "and/or actuators.dofs",
        ),
        ("layouts: {tip: {actuators.dofs: [4]}}", "pod.layouts.tip: actuators.dofs:"),
        (
            "layouts: {one: {sensors.channels: [[3, displacement]]}}",
            "pod.layouts.one: identification.validation_orders:",
        ),
        (
            "fractions: {a: {open_loop: [0.0, 0.01]}}, layouts: {a: {}, b: {}}",
            "pod.fractions: b: missing; the per-layout form gives every layout of pod.layouts its "
            "fractions",
        ),
        (
            "fractions: {a: {open_loop: [0.01]}, c: {open_loop: [0.01]}}, layouts: {a: {}}",
            "pod.fractions: c: not a layout of pod.layouts (a)",
        ),
        (
            "fractions: {a: {position: [0.01]}}, layouts: {a: {}}",
            "pod.fractions: a: position: not a case the base config runs",
        ),
        (
            "fractions: {a: {open_loop: [0.01]}, b: [0.01]}, layouts: {a: {}, b: {}}",
            "pod.fractions: expected a list per case or a mapping of cases per layout, not both",
        ),
        (
            "fractions: {a: {open_loop: [1.5]}}, layouts: {a: {}}",
            "pod.fractions: a: open_loop: must be < 1",
        ),
        ("fractions: auto, layouts: {a: {}}", "pod.fractions: auto: not with pod.layouts"),
        (
            "layouts: {sparse: {sensors.channels: [[1, displacement], [3, displacement]]}}",
            "pod.layouts: none identifies M, D and K in full, so no campaign can run",
        ),
        (
            "lengths: {trial.samples: [1000, 2000]}, layouts: {a: {}}",
            "pod.lengths: not with pod.layouts",
        ),
    ],
)
def test_bad_layout_studies_exit_2_with_one_line_before_any_work(tmp_path, capsys, extra, message):
    fractions = "" if extra.startswith("fractions") else "fractions: [0.0, 0.01], "
    _refused(
        tmp_path, capsys, f"control: {{cases: [open_loop]}}\npod: {{{fractions}{extra}}}\n", message
    )


def test_per_layout_fractions_need_layouts(tmp_path, capsys):
    text = "control: {cases: [open_loop]}\npod: {fractions: {a: {open_loop: [0.01]}}}\n"
    _refused(
        tmp_path, capsys, text, "pod.fractions: a mapping of cases per layout needs pod.layouts"
    )


def test_a_closed_loop_a_layout_cannot_run_is_refused_naming_the_layout(tmp_path, capsys):
    text = (
        "control: {cases: [open_loop, full_state]}\n"
        f"pod: {{fractions: [0.0, 0.01], layouts: {{acc: {{sensors.channels: {ACCELEROMETERS}}}}}}}\n"
    )
    _refused(tmp_path, capsys, text, "pod.layouts.acc: control.cases: full_state")


def _refused(tmp_path, capsys, text, message):
    """``sma-rig pod`` on a file of ``text`` exits 2 with one line holding ``message``, no output."""
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["pod", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sma-rig: error: {path}: ") and message in err[0], (
        err
    )
    assert not out.exists()


@pytest.mark.parametrize(
    "name, scatter",
    [
        ("layout_study", "fixed"),
        ("layout_study_per_trial", "per_trial"),
        ("layout_study_5dof", "fixed"),
        ("layout_study_5dof_per_trial", "per_trial"),
    ],
)
def test_the_example_layout_studies_are_valid(repo_root, name, scatter):
    pod = load_pod(repo_root / "docs" / "pod" / f"{name}.yaml")
    assert pod.cases == ("open_loop", "every_channel") and pod.base.structure.scatter == scatter
    assert pod.studied_layouts() == (
        "displacement_everywhere",
        "accelerometers_everywhere",
        "accelerometers_tip_actuator",
        "accelerometers_base_actuator",
        "mixed",
    )
    assert list(pod.excluded()) == ["sparse"]
    assert pod.excluded()["sparse"]["identifiable"] == "modal"
    assert pod.at_layout("displacement_everywhere").base.layout.is_every_mass
    dofs = pod.base.structure.dofs
    assert pod.at_layout("accelerometers_tip_actuator").base.layout.actuators == (dofs,)
    assert pod.at_layout("accelerometers_base_actuator").base.layout.actuators == (1,)
