"""The report of a POD study: POD curves, the a90/95 and false-call tables, and a headline.

:func:`write_pod_report` writes into a directory

* ``pod_curves.png``: per element the damaged spring lowers, each loop's
  fitted POD curve, its likelihood-ratio lower band, the noncentral-t
  prediction of the t test (the model check) and the hit/miss points;
* ``length_of_test.png`` (with ``pod.lengths``): each loop's a90/95 against
  the trial length;
* ``report.md``: the headline, the a90/95 table, the SMA gain, the false
  calls and the model check, every sentence generated from ``pod.json``.

A layout study's report has instead the layout table (a90, a90/95, false-call
rate and localization per layout and loop), the layouts left out with what they
identify, ``layouts.png`` (a90/95 and localization bars per layout and loop),
and per studied layout its a90/95 and false-call tables and
``pod_curves_<layout>.png``.

Rendering only: the numbers are :func:`sma_nodes.core.studies.pod.analyse`'s.
"""

import math
from pathlib import Path

import numpy as np
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..core.statistics.detection import element_name, spring_signature
from ..core.statistics.hitmiss import HitMissFit, lr_band, t_test_pod
from .style import case_color, case_label, new_figure, save_figure, styled

__all__ = [
    "headline",
    "a90_table",
    "pod_markdown",
    "pod_curves_figure",
    "length_of_test_figure",
    "layout_document",
    "layout_table",
    "excluded_lines",
    "layout_figure",
    "write_pod_report",
]

#: Largest gap between the fitted and the t-test POD still called agreement.
MODEL_AGREEMENT = 0.1
_BAND_PROBABILITIES = np.linspace(0.05, 0.95, 19)


def _pct(fraction) -> str:
    """A loss in percent; beyond a whole spring (an extrapolation) only as ``> 100 %``."""
    if fraction is None:
        return "n/a"
    return "> 100 %" if fraction > 1 else f"{100 * fraction:.3g} %"


def _damaged(document: dict) -> tuple:
    config = document["config"]
    spring, dofs = config["damage"]["spring"], config["structure"]["dofs"]
    return spring, spring_signature(spring, dofs)


def _own_element(document: dict) -> str:
    return element_name(document["config"]["damage"]["spring"] - 1)


def headline(document: dict) -> str:
    """One sentence: each loop's a90/95 on the damaged spring's element and the SMA gain."""
    spring, _ = _damaged(document)
    name = _own_element(document)
    parts = []
    for case, fits in document["cases"].items():
        fit = fits[name]
        value = _pct(fit["a90_95"]) if fit["exists"] else "none"
        parts.append(f"{case_label(case)} {value}")
    text = (
        f"a90/95 of a spring-{spring} stiffness loss (element {name}, likelihood-ratio bound): "
        + ", ".join(parts)
        + "."
    )
    for case, gain in document.get("gain", {}).items():
        if gain["ratio"] is None:
            text += f" {case_label(case)} against open loop: no gain can be given ({gain['why']})."
            continue
        interval = (
            f" (95 % interval {gain['low']:.2f} to {gain['high']:.2f})"
            if gain["low"] is not None
            else ""
        )
        verb = "finds" if gain["ratio"] > 1 else "needs"
        size = "smaller" if gain["ratio"] > 1 else "larger"
        factor = gain["ratio"] if gain["ratio"] > 1 else 1 / gain["ratio"]
        undecided = gain["low"] is not None and gain["low"] <= 1 <= gain["high"]
        text += (
            f" {case_label(case)} {verb} a {factor:.2f}x {size} loss at 90 % POD than open loop"
            f" (a90 ratio {gain['ratio']:.2f}{interval}"
            + ("; the interval holds 1, so no gain or loss is shown" if undecided else "")
            + ")."
        )
    return text


def _markdown_table(header: str, rows) -> list:
    """The lines of a Markdown table: ``header`` (its cells between `` | ``), its rule, then a
    line per row of cells."""
    return [
        f"| {header} |",
        "|---" * (header.count(" | ") + 1) + "|",
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def _failed_section(document: dict) -> list:
    """The lines of the failed campaigns' section (none if every campaign ran)."""
    failed = document["campaigns"]["errors"]
    return ["## Failed campaigns", "", *(f"- {e}" for e in failed), ""] if failed else []


def a90_table(document: dict) -> str:
    """The Markdown table of a50, a90 and both a90/95 bounds per loop and changed element."""
    _, changed = _damaged(document)
    rows = []
    for case, fits in document["cases"].items():
        for i in changed:
            fit = fits[element_name(i)]
            rows.append(
                [
                    case_label(case),
                    element_name(i),
                    _pct(fit["a50"]),
                    _pct(fit["a90"]),
                    _pct(fit["a90_95"]) if fit["exists"] else "does not exist",
                    _pct(fit["a90_95_wald"]),
                    f"{fit['link']}, {fit['scale']}",
                    f"{fit['hits']} / {fit['n']}",
                ]
            )
    header = "Loop | Element | a50 | a90 | a90/95 (LR) | a90/95 (Wald) | link, scale | hits / n"
    return "\n".join(_markdown_table(header, rows))


def _why_lines(document: dict) -> list:
    lines = []
    for case, fits in document["cases"].items():
        for name, fit in fits.items():
            if not fit["exists"]:
                lines.append(f"- {case_label(case)}, {name}: no a90/95: {fit['why']}.")
            lines += [f"- {case_label(case)}, {name}: warning: {w}." for w in fit["warnings"]]
    return lines


def _false_call_lines(document: dict) -> list:
    rows, notes = [], []
    for case, calls in document["false_calls"].items():
        rows.append(
            [
                case_label(case),
                f"{calls['k']} / {calls['n']}",
                f"{calls['upper50']:.3g}",
                f"{calls['upper95']:.3g}",
            ]
        )
        notes += [f"- {case_label(case)}: warning: {w}." for w in calls["warnings"]]
    lines = _markdown_table("Loop | flags / chances | upper 50 % | upper 95 %", rows)
    return lines + ([""] + notes if notes else [])


def _model_lines(document: dict) -> list:
    _, changed = _damaged(document)
    lines = []
    for case, fits in document["cases"].items():
        for i in changed:
            model = fits[element_name(i)]["model"]
            if not model or model["max_difference"] is None:
                continue
            gap, at = model["max_difference"], model["at"]
            verdict = (
                f"agree within {gap:.2f}"
                if gap <= MODEL_AGREEMENT
                else f"**disagree** by up to {gap:.2f} at {_pct(at)}"
            )
            lines.append(
                f"- {case_label(case)}, {element_name(i)}: the fitted POD and the t test's "
                f"noncentral-t prediction (a90 {_pct(model['a90'])}, from the campaigns' own "
                f"spread {model['std']:.3g} N/m and change {model['slope']:.3g} N/m per unit loss) "
                f"{verdict}."
            )
    return lines


#: The loss the length-of-test section asks each loop to find at a90/95.
TARGET_LOSS = 0.005


def _length_lines(document: dict) -> list:
    lengths = document.get("lengths")
    if not lengths:
        return []
    key, values = lengths["key"], lengths["values"]
    rows, needs = [], []
    for case, entry in lengths["cases"].items():
        rows.append(
            [case_label(case), *(_pct(b) if b is not None else "none" for b in entry["a90_95"])]
        )
        enough = [v for v, b in zip(values, entry["a90_95"]) if b is not None and b <= TARGET_LOSS]
        shortest = " (already the shortest tested)" if enough and enough[0] == values[0] else ""
        needs.append(
            f"- {case_label(case)}: finds a {_pct(TARGET_LOSS)} loss at a90/95 from {key} = "
            f"{enough[0]}{shortest}"
            if enough
            else f"- {case_label(case)}: does not find a {_pct(TARGET_LOSS)} loss at a90/95 at any "
            f"{key} tested (up to {values[-1]})"
        )
    header = " | ".join(["Loop", *(f"{key.split('.')[1]} {v}" for v in values)])
    lines = [f"a90/95 on {lengths['element']} against {key}:", "", *_markdown_table(header, rows)]
    return lines + [""] + needs


def pod_markdown(document: dict, figures: dict = None) -> str:
    """``report.md`` of a POD study (``figures``: name -> path relative to the report)."""
    pod = document["pod"]
    grids = "; ".join(
        f"{case_label(c)} {', '.join(f'{100 * f:g}' for f in g)} %" for c, g in pod["grids"].items()
    )
    lines = [
        "# Probability of detection",
        "",
        f"**{headline(document)}**",
        "",
        f"Hit: p < {pod['significance']} and T > 0 on the element. {pod['repeats']} campaigns per "
        f"fraction, each with its own seed; fractions: {grids}. "
        f"{document['campaigns']['run']} campaigns, {document['campaigns']['failed']} failed.",
        "",
        "## a90/95",
        "",
        a90_table(document),
        "",
    ]
    why = _why_lines(document)
    if why:
        lines += why + [""]
    if figures and "pod_curves" in figures:
        lines += [f"![POD curves]({figures['pod_curves']})", ""]
    lines += ["## False calls", "", *_false_call_lines(document), ""]
    lengths = _length_lines(document)
    if lengths:
        lines += ["## Length of test", "", *lengths, ""]
        if figures and "length_of_test" in figures:
            lines += [f"![a90/95 against the length of test]({figures['length_of_test']})", ""]
    model = _model_lines(document)
    if model:
        lines += ["## Model check", "", *model, ""]
    lines += _failed_section(document)
    return "\n".join(lines)


def pod_curves_figure(document: dict, rows) -> object:
    """Fitted POD, LR lower band, t-test model and hit/miss points, a panel per changed element."""
    _, changed = _damaged(document)
    significance = document["pod"]["significance"]
    cases = list(document["cases"])
    with styled():
        fig = new_figure(5.2 * len(changed) + 1.5, 4.4)
        axes = fig.subplots(1, len(changed), squeeze=False)[0]
        for ax, i in zip(axes, changed):
            name = element_name(i)
            for c, case in enumerate(cases):
                color = case_color(case, c)
                mine = [
                    r for r in rows if r["case"] == case and r["element"] == i and r["fraction"] > 0
                ]
                if not mine:
                    continue
                sizes = np.array([r["fraction"] for r in mine])
                hits = np.array([r["hit"] for r in mine])
                offset = 0.02 * (c + 1)
                ax.plot(
                    100 * sizes,
                    np.where(hits, 1 + offset, -offset),
                    ls="none",
                    marker="|",
                    color=color,
                    alpha=0.6,
                )
                entry = document["cases"][case][name]
                fit = HitMissFit(**{k: v for k, v in entry.items() if k != "model"})
                grid = np.geomspace(sizes.min() / 2, sizes.max() * 1.5, 200)
                if fit.params is not None:
                    ax.plot(100 * grid, fit.pod(grid), color=color, label=case_label(case))
                    band = lr_band(sizes, hits, fit, _BAND_PROBABILITIES, limit=1.0)
                    ax.plot(100 * band, _BAND_PROBABILITIES, color=color, ls="--", lw=1)
                model = entry["model"]
                if model and model["slope"] > 0:
                    n_h, n_d = model["trials"]
                    effect = model["slope"] * grid / (model["std"] * math.sqrt(1 / n_h + 1 / n_d))
                    ax.plot(
                        100 * grid,
                        t_test_pod(effect, n_h + n_d - 2, significance),
                        color=color,
                        ls=":",
                        lw=1.2,
                    )
                if entry["exists"]:
                    ax.plot(100 * entry["a90_95"], 0.9, marker="v", color=color, ms=7)
            ax.axhline(0.9, color="0.6", lw=0.8)
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(f"stiffness loss of spring {document['config']['damage']['spring']} (%)")
            ax.set_ylabel(f"POD of {name}")
            ax.set_title(name)
            ax.set_ylim(-0.12, 1.12)
            ax.grid(True, alpha=0.25)
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right upper", frameon=False)
        fig.suptitle(
            "POD: fit (solid), LR 95 % lower band (dashed), t-test model (dotted), "
            "a90/95 (triangle), hits and misses (ticks)",
            fontsize=10,
        )
    return fig


def length_of_test_figure(document: dict):
    """a90/95 of each loop against the ``lengths`` key, with the target loss marked."""
    lengths = document["lengths"]
    with styled():
        fig = new_figure(6.4, 4.2)
        ax = fig.subplots()
        for c, (case, entry) in enumerate(lengths["cases"].items()):
            values = [v for v, b in zip(lengths["values"], entry["a90_95"]) if b is not None]
            bounds = [100 * b for b in entry["a90_95"] if b is not None]
            ax.plot(values, bounds, marker="o", color=case_color(case, c), label=case_label(case))
        ax.axhline(
            100 * TARGET_LOSS, color="0.5", ls="--", lw=0.9, label=f"{_pct(TARGET_LOSS)} loss"
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        # plain numbers: the tested lengths on x, 1-2-5 steps of % loss on y
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.set_xticks(lengths["values"])
        # the tested lengths set the range: with no point drawn (no length reached an a90/95) a
        # log axis has none of its own and cannot be drawn
        ax.set_xlim(min(lengths["values"]) / 1.25, max(lengths["values"]) * 1.25)
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(plain)
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(lengths["key"])
        ax.set_ylabel(f"a90/95 of {lengths['element']} (% loss)")
        ax.set_title("How long must a test be? (missing points: no a90/95)")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(frameon=False)
    return fig


# --------------------------------------------------------------------------- layout study


def layout_document(document: dict, name: str) -> dict:
    """Layout ``name``'s part of a layout study's document, shaped as a study without layouts
    (``cases``, ``false_calls``, ``gain``), so the tables and curves above draw it."""
    return {**document, **document["layouts"][name]}


def _rate_text(rate, counts) -> str:
    return "n/a" if rate is None else f"{100 * rate:.0f} % ({counts[0]} / {counts[1]})"


def layout_table(document: dict) -> str:
    """The Markdown table of a layout study: per layout and loop, on the damaged spring's element."""
    element = _own_element(document)
    rows = [
        [
            row["layout"],
            case_label(row["case"]),
            _pct(row["a90"]),
            _pct(row["a90_95"]) if row["a90_95"] is not None else "does not exist",
            _rate_text(row["false_call_rate"], row["false_calls"]),
            _rate_text(row["localization"], row["located"]),
        ]
        for row in document["layout_table"]
    ]
    header = (
        f"Layout | Loop | a90 ({element}) | a90/95 ({element}) | false-call rate | localization"
    )
    return "\n".join(_markdown_table(header, rows))


def excluded_lines(document: dict) -> list:
    """One line per layout left out of the numbers, with what it identifies."""
    return [
        f"- {name} ({record['description']}): left out: {record['statement']}."
        for name, record in document["excluded"].items()
    ]


def _layout_markdown(document: dict, figures: dict) -> str:
    """``report.md`` of a layout study."""
    pod = document["pod"]
    spring, _ = _damaged(document)
    lines = [
        "# Probability of detection per sensor/actuator layout",
        "",
        f"Spring {spring} loses stiffness. Hit: p < {pod['significance']} and T > 0 on the "
        f"element. {pod['repeats']} campaigns per fraction and layout, paired: campaign "
        "(fraction, repeat) has one seed in every layout. False-call rate: flags on the elements "
        "the loss does not change and on every element at fraction 0. Localization: the share "
        "of damaged campaigns whose flagged elements are exactly the damaged spring's "
        f"signature. {document['campaigns']['run']} campaigns, "
        f"{document['campaigns']['failed']} failed.",
        "",
        layout_table(document),
        "",
    ]
    if "layouts" in figures:
        lines += [f"![a90/95 and localization per layout]({figures['layouts']})", ""]
    excluded = excluded_lines(document)
    if excluded:
        lines += ["## Layouts left out", "", *excluded, ""]
    for name, result in document["layouts"].items():
        single = layout_document(document, name)
        lines += [f"## {name}", "", f"{result['layout']['description']}.", "", headline(single), ""]
        lines += [a90_table(single), "", *_why_lines(single), ""]
        lines += ["False calls:", "", *_false_call_lines(single), ""]
        if f"pod_curves_{name}" in figures:
            lines += [f"![POD curves, {name}]({figures[f'pod_curves_{name}']})", ""]
    lines += _failed_section(document)
    return "\n".join(lines)


def layout_figure(document: dict):
    """a90/95 and localization bars, a group per layout, a bar per loop, each with its value."""
    table = document["layout_table"]
    names = list(document["layouts"])
    cases = list(dict.fromkeys(row["case"] for row in table))
    spring, changed = _damaged(document)
    width = 0.8 / max(len(cases), 1)
    with styled():
        fig = new_figure(max(6.4, 1.3 * len(names) + 2.5), 6.4)
        bound_ax, located_ax = fig.subplots(2, 1, sharex=True)
        for c, case in enumerate(cases):
            mine = {row["layout"]: row for row in table if row["case"] == case}
            x = np.arange(len(names)) - 0.4 + width * (c + 0.5)
            color = case_color(case, c)
            bounds = [mine[n]["a90_95"] if n in mine else None for n in names]
            bars = bound_ax.bar(
                x,
                [100 * b if b is not None else 0.0 for b in bounds],
                width * 0.92,
                color=color,
                label=case_label(case),
            )
            # a missing bound has no bar: the label says so instead of a zero
            bound_ax.bar_label(
                bars, [_pct(b) if b is not None else "none" for b in bounds], fontsize=8
            )
            rates = [mine[n]["localization"] if n in mine else None for n in names]
            bars = located_ax.bar(
                x, [100 * r if r is not None else 0.0 for r in rates], width * 0.92, color=color
            )
            located_ax.bar_label(
                bars, [f"{100 * r:.0f} %" if r is not None else "n/a" for r in rates], fontsize=8
            )
        bound_ax.set_ylim(0, None)
        bound_ax.margins(y=0.15)
        bound_ax.set_ylabel(f"a90/95 of {_own_element(document)} (% loss)")
        bound_ax.set_title(
            f"Smallest loss of spring {spring} found: a90/95 (lower is better; none: no bound)"
        )
        bound_ax.grid(True, axis="y", alpha=0.25)
        fig.legend(*bound_ax.get_legend_handles_labels(), loc="outside right upper", frameon=False)
        located_ax.set_ylim(0, 112)
        located_ax.set_ylabel("damaged campaigns located (%)")
        signature = ", ".join(element_name(i) for i in changed)
        located_ax.set_title(f"Localization: flagged elements exactly {signature}")
        located_ax.grid(True, axis="y", alpha=0.25)
        located_ax.set_xticks(np.arange(len(names)), names, rotation=20, ha="right")
    return fig


def write_pod_report(document: dict, rows, out_dir) -> dict:
    """Write ``pod_curves.png``, ``length_of_test.png`` (with ``lengths``) and ``report.md``;
    of a layout study ``layouts.png``, ``pod_curves_<layout>.png`` and ``report.md``.

    Returns ``name -> path``.
    """
    out_dir = Path(out_dir)
    if "layouts" in document:
        return _write_layout_report(document, rows, out_dir)
    files = {
        "pod_curves": save_figure(pod_curves_figure(document, rows), out_dir / "pod_curves.png")
    }
    if document.get("lengths"):
        files["length_of_test"] = save_figure(
            length_of_test_figure(document), out_dir / "length_of_test.png"
        )
    relative = {name: path.name for name, path in files.items()}
    report = out_dir / "report.md"
    report.write_text(pod_markdown(document, relative) + "\n")
    files["report"] = report
    return files


def _write_layout_report(document: dict, rows, out_dir: Path) -> dict:
    files = {}
    if document["layouts"]:
        files["layouts"] = save_figure(layout_figure(document), out_dir / "layouts.png")
    for name in document["layouts"]:
        mine = [r for r in rows if r["layout"] == name]
        files[f"pod_curves_{name}"] = save_figure(
            pod_curves_figure(layout_document(document, name), mine),
            out_dir / f"pod_curves_{name}.png",
        )
    report = out_dir / "report.md"
    report.write_text(_layout_markdown(document, {n: p.name for n, p in files.items()}) + "\n")
    files["report"] = report
    return files
