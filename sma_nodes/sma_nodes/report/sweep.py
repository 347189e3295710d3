"""The report of a detection-power sweep: curves, gain heat maps, tables and a verdict.

:func:`write_sweep_report` writes into a directory

* ``detection_<key>.png`` for every numeric grid key: the detection rate of
  each diagonal element against that key, one line per case with its 95 %
  Wilson interval, a panel row per combination of the other grid keys;
* ``gain_heatmap.png``: the detection-rate gain of each closed-loop case over
  the open loop on the damaged spring's own element ``K_ss``, over two grid
  keys (a panel row per combination of any further keys);
* ``report.md``: the table of detection rates and a verdict generated from
  the numbers (:func:`~sma_nodes.core.studies.sweep_findings.sweep_findings`).

The verdict compares, at every grid point with damage, the closed-loop
detection rate of ``K_ss`` with the open loop's: SMA *pays off* where the
Wilson intervals are apart. Why or why not comes from ``T`` against
``T_true`` in open loop: ``T / T_true`` at or above
:data:`~sma_nodes.core.statistics.detection.SCATTER_CAPPED` is scatter-capped (the structures' own
scatter limits T, which no loop can lift), below
:data:`~sma_nodes.core.statistics.detection.IDENTIFICATION_CAPPED` or with an infinite ``T_true`` (a
fixed structure) identification-limited (what SMA's sensitivity gain acts on).
"""

import math
from pathlib import Path

import numpy as np

from ..core.statistics.detection import (
    IDENTIFICATION_CAPPED,
    LARGE_K_ERROR,
    SCATTER_CAPPED,
    element_name,
)
from ..core.studies.sweep_findings import point_setting, sweep_findings
from .style import case_color, case_label, new_figure, save_figure, styled

__all__ = [
    "numeric_keys",
    "sweep_table",
    "verdict_markdown",
    "detection_figure",
    "gain_heatmap_figure",
    "write_sweep_report",
]


def numeric_keys(document: dict) -> list:
    """Grid keys whose values are all numbers (curves are drawn against these)."""

    def numeric(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    return [k for k, values in document["sweep"]["grid"].items() if all(numeric(v) for v in values)]


def _points_by(document: dict, keys: list) -> list:
    """Points grouped by their values of the other grid keys: ``[(other settings, [points])]``."""
    groups = {}
    for point in document["points"]:
        rest = tuple((k, v) for k, v in point["settings"].items() if k not in keys)
        groups.setdefault(repr(rest), (rest, []))[1].append(point)  # repr: values may be lists
    return list(groups.values())


def _label(settings) -> str:
    return ", ".join(f"{k} = {v}" for k, v in settings) or "all points"


def _dofs(document: dict) -> int:
    return max(
        (len(r["detection_rate"]) for p in document["points"] for r in p["cases"].values()),
        default=0,
    )


def _cases(document: dict) -> list:
    return list(document["config"]["control"]["cases"])


# --------------------------------------------------------------------------- text


def _num(value, digits=2) -> str:
    return "inf" if value is None else f"{value:.{digits}f}"


def _rate(rate, ci) -> str:
    return f"{rate:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"


def _settings_text(settings: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in settings.items())


def _error_text(error) -> str:
    """A mean relative K error in percent; an outlier's absurd one in scientific notation."""
    if error is None:
        return "n/a"
    return f"{100 * error:.2f} %" if error < 1 else f"{100 * error:.1e} %"


def _table_rows(document: dict):
    for point in document["points"]:
        settings = _settings_text(point["settings"])
        if not point["cases"]:
            yield settings, "(all failed)", [], "", "", ""
        for case, result in point["cases"].items():
            rates = [
                _rate(r, ci) for r, ci in zip(result["detection_rate"], result["detection_ci"])
            ]
            T = "/".join(_num(v, 1) for v in result["T_mean"])
            T_true = "/".join(_num(v, 1) for v in result["T_true_mean"])
            error = _error_text(result["K_error_mean"])
            failed = f", {point['failed']} failed" if point["failed"] else ""
            yield settings, f"{case} ({point['repeats']}{failed})", rates, T, T_true, error
            settings = ""


def sweep_table(document: dict) -> str:
    """Plain-text table: detection rate [95 % Wilson interval] per point, case and element."""
    dofs = _dofs(document)
    rows = list(_table_rows(document))
    width = max([len("point")] + [len(r[0]) for r in rows])
    header = f"{'point':<{width}}  {'case (repeats)':<22}" + "".join(
        f"  {element_name(i):<18}" for i in range(dofs)
    )
    header += f"  {'T mean':<18}  {'T_true mean':<18}  K error"
    lines = [header]
    for settings, case, rates, T, T_true, error in rows:
        lines.append(
            f"{settings:<{width}}  {case:<22}"
            + "".join(f"  {r:<18}" for r in rates)
            + f"  {T:<18}  {T_true:<18}  {error}"
        )
    return "\n".join(lines)


def _table_markdown(document: dict) -> list:
    dofs = _dofs(document)
    lines = [
        "| point | case (repeats) | "
        + " | ".join(f"{element_name(i)} rate [95 % CI]" for i in range(dofs))
        + " | T mean | T_true mean | K error |",
        "|---|---|" + "---:|" * dofs + "---:|---:|---:|",
    ]
    for settings, case, rates, T, T_true, error in _table_rows(document):
        lines.append(
            f"| {settings} | {case} | "
            + " | ".join(rates + [""] * (dofs - len(rates)))
            + f" | {T} | {T_true} | {error} |"
        )
    return lines


_WHY = {
    "identification": "identification-limited: T is well below T_true (infinite T_true: a fixed "
    "structure), so the "
    "larger relative stiffness change SMA makes is what raises T",
    "scatter": "scatter-capped: open-loop T is already close to T_true, the structures' own "
    "scatter sets the ceiling "
    "and no loop can lift T above it",
    "both": "structural scatter and identification error both limit T",
}


def _comparison_text(c: dict) -> str:
    factor = ""
    if c["T"] is not None and c["open_T"] is not None and c["open_T"] > 0:
        factor = f", x{c['T'] / c['open_T']:.1f}"
    return (
        f"{_settings_text(c['settings'])}: {case_label(c['case'])} {_rate(c['rate'], c['ci'])} vs "
        f"open loop {_rate(c['open_rate'], c['open_ci'])} on {element_name(c['element'])} "
        f"(T = {_num(c['T'])} vs {_num(c['open_T'])}{factor}; "
        f"T_true = {_num(c['T_true'])} vs {_num(c['open_T_true'])})"
    )


_REASONS = {
    "saturated": "open loop already detects the damage in every repeat, so there is nothing to "
    "gain in detection (SMA's larger T is a margin only)",
    "undetected": "neither loop detects the damage in any repeat: it is below what this test "
    "length, noise and scatter resolve",
    "breakdown": "the closed loop's identification breaks down (mean K error above "
    f"{100 * LARGE_K_ERROR:g} % of ||K_true||), so its rate means nothing: a damage near the "
    "stiffness fraction SMA leaves (gamma = {gamma}) can leave a true loop without static "
    "stiffness",
    "worse": "the closed loop detects it *less* often than the open loop",
    "unclear": "the Wilson intervals overlap: this many repeats do not resolve the difference",
}


def _verdict_groups(rest: list, gamma) -> list:
    lines = []
    for verdict, reason in _REASONS.items():
        reason = reason.replace("{gamma}", str(gamma))
        group = [c for c in rest if c["verdict"] == verdict]
        if not group:
            continue
        if verdict == "breakdown":
            errors = ", ".join(_error_text(c["K_error"]) for c in group)
            why = f"mean K error {errors}"
        else:
            limits = sorted({c["limit"] for c in group})
            why = "open loop there: " + "; ".join(_WHY[k] for k in limits)
        lines += [f"- {reason} ({len(group)} pair(s); {why}):"]
        lines += [f"  - {_comparison_text(c)}" for c in group]
    return lines


def verdict_markdown(document: dict) -> str:
    """The ``## Verdict`` section of the sweep report, generated from the sweep findings."""
    findings = sweep_findings(document)
    comparisons, significance = findings["comparisons"], findings["significance"]
    lines = ["## Verdict", ""]
    paying = [c for c in comparisons if c["verdict"] == "pays_off"]
    if not comparisons:
        lines += [
            "No grid point has both damage and an open-loop case to compare against, so "
            "there is no verdict on SMA.",
            "",
        ]
    elif paying:
        lines += [
            f"**SMA pays off** at {len(paying)} of {len(comparisons)} point/case pairs: the "
            "closed-loop detection rate of the damaged spring's element K_ss lies above the "
            "open loop's, the 95 % Wilson intervals apart.",
            "",
        ]
        for limit in ("identification", "both", "scatter"):
            group = [c for c in paying if c["limit"] == limit]
            if group:
                lines += [f"- where open loop is {_WHY[limit]}:"]
                lines += [f"  - {_comparison_text(c)}" for c in group]
        lines.append("")
    else:
        lines += [
            "**SMA does not pay off anywhere on this grid**: at no point is a closed-loop "
            "detection rate above the open loop's with the Wilson intervals apart "
            f"({len(comparisons)} point/case pairs).",
            "",
        ]
    rest = [c for c in comparisons if c["verdict"] != "pays_off"]
    if rest:
        lines += [
            "**Where it does not pay off, and why** (T and T_true: closed loop vs open loop, "
            "means over the repeats; xN: the closed loop's T over the open loop's):",
            "",
        ]
        gamma = document["config"]["control"]["target_stiffness_fraction"]
        lines += _verdict_groups(rest, gamma) + [""]
    alarms = findings["false_alarms"]
    chance = f"about {findings['chance_alarms']:.2g} such flags are expected by chance alone"
    if alarms:
        lines += [
            f"**False alarms**: {len(alarms)} element(s) that the damage does not lower are "
            f"detected more often than the significance level {significance} allows (lower "
            f"Wilson bound above it); over all the elements tested {chance}:",
            "",
        ]
        lines += [
            f"- {_settings_text(a['settings'])}: {case_label(a['case'])} "
            f"{element_name(a['element'])} {_rate(a['rate'], a['ci'])}"
            for a in alarms
        ]
    else:
        lines += [
            "**False alarms**: none. Every element the damage does not lower (every element "
            "at damage.fraction 0) has a Wilson interval reaching down to the significance "
            f"level {significance} ({chance})."
        ]
    lines += [
        "",
        f"*Rules:* detected = p < {significance} and T > 0 in a campaign; the rate is "
        "over the repeats of a point. Pays off = closed-loop interval entirely above the "
        "open loop's on K_ss of the damaged spring s. Open-loop T/T_true >= "
        f"{SCATTER_CAPPED}: scatter-capped; < {IDENTIFICATION_CAPPED} or T_true infinite: "
        "identification-limited.",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures


def detection_figure(document: dict, key: str):
    """Detection rate against the numeric grid key ``key``: a column per ``K_ii``, a row per
    combination of the other grid keys."""

    groups = _points_by(document, [key])
    cases = _cases(document)
    dofs = _dofs(document)
    significance = document["sweep"]["significance"]
    with styled():
        fig = new_figure(3.6 * dofs + 1.0, 2.9 * len(groups) + 0.8)
        axes = fig.subplots(len(groups), dofs, squeeze=False, sharex=True, sharey=True)
        for row, (rest, points) in enumerate(groups):
            points = sorted(points, key=lambda p: p["settings"][key])
            x = np.array([p["settings"][key] for p in points], float)
            spacing = np.diff(np.unique(x)).min() if np.unique(x).size > 1 else 1.0
            for i in range(dofs):
                ax = axes[row][i]
                for c, case in enumerate(cases):
                    have = [p for p in points if case in p["cases"]]
                    if not have:
                        continue
                    xs = np.array([p["settings"][key] for p in have], float)
                    rate = np.array([p["cases"][case]["detection_rate"][i] for p in have])
                    ci = np.array([p["cases"][case]["detection_ci"][i] for p in have])
                    color = case_color(case, c)
                    ax.fill_between(xs, ci[:, 0], ci[:, 1], color=color, alpha=0.12, lw=0)
                    dodge = (c - (len(cases) - 1) / 2) * 0.08 * spacing  # intervals side by side
                    ax.errorbar(
                        xs + dodge,
                        rate,
                        yerr=[rate - ci[:, 0], ci[:, 1] - rate],
                        color=color,
                        marker="o",
                        ms=4,
                        capsize=3,
                        lw=1.4,
                        label=case_label(case) if row == 0 and i == 0 else None,
                    )
                ax.axhline(
                    significance,
                    color="0.4",
                    ls=":",
                    lw=0.9,
                    label=f"significance {significance}" if row == 0 and i == 0 else None,
                )
                ax.set_ylim(-0.04, 1.04)
                ax.set_xticks(x, [f"{v:g}" for v in x], rotation=45)
                ax.grid(True, alpha=0.25)
                if row == 0:
                    ax.set_title(element_name(i))
                if row == len(groups) - 1:
                    ax.set_xlabel(key)
                if i == 0:
                    ax.set_ylabel(f"detection rate\n({_label(rest)})" if rest else "detection rate")
        fig.legend(loc="outside lower center", ncol=len(cases) + 1, frameon=False)
        fig.suptitle(
            f"Detection rate against {key} (95 % Wilson intervals, p < {significance} and T > 0)",
            fontsize=12,
        )
    return fig


def _heat_keys(document: dict) -> list:
    """The two grid keys of the heat map: numeric keys first, then the others, in file order."""
    grid = list(document["sweep"]["grid"])
    numeric = numeric_keys(document)
    return (numeric + [k for k in grid if k not in numeric])[:2]


def gain_heatmap_figure(document: dict):
    """Closed-loop minus open-loop detection rate on ``K_ss`` over two grid keys.

    A panel per closed-loop case, a panel row per combination of any further grid keys.
    """

    keys = _heat_keys(document)
    closed = [c for c in _cases(document) if c != "open_loop"]
    groups = _points_by(document, keys)
    values = {k: list(document["sweep"]["grid"][k]) for k in keys}
    x_key, y_key = keys[0], (keys[1] if len(keys) > 1 else None)
    y_values = values[y_key] if y_key else [None]
    with styled():
        fig = new_figure(
            max(4.8, 1.0 * len(values[x_key]) + 2.2) * len(closed),
            1.0 * len(y_values) * len(groups) + 2.4,
        )
        axes = fig.subplots(len(groups), len(closed), squeeze=False)
        image = None
        for row, (rest, points) in enumerate(groups):
            for col, case in enumerate(closed):
                ax = axes[row][col]
                gain = np.full((len(y_values), len(values[x_key])), np.nan)
                for point in points:
                    if case not in point["cases"] or "open_loop" not in point["cases"]:
                        continue
                    element = point_setting(document, point, "damage.spring") - 1
                    xi = values[x_key].index(point["settings"][x_key])
                    yi = y_values.index(point["settings"][y_key]) if y_key else 0
                    gain[yi, xi] = (
                        point["cases"][case]["detection_rate"][element]
                        - point["cases"]["open_loop"]["detection_rate"][element]
                    )
                image = ax.imshow(gain, cmap="RdBu", vmin=-1, vmax=1, aspect="auto", origin="lower")
                for (yi, xi), v in np.ndenumerate(gain):
                    ax.text(
                        xi,
                        yi,
                        "n/a" if math.isnan(v) else f"{v:+.2f}",
                        ha="center",
                        va="center",
                        fontsize=8.5,
                        color="white" if abs(v) > 0.6 else "black",
                    )
                ax.set_xticks(range(len(values[x_key])), [str(v) for v in values[x_key]])
                ax.set_yticks(range(len(y_values)), [str(v) for v in y_values] if y_key else [""])
                ax.set_xlabel(x_key)
                if y_key:
                    ax.set_ylabel(y_key)
                ax.set_title(
                    f"{case_label(case)} \u2212 open loop" + (f"\n({_label(rest)})" if rest else "")
                )
        if image is not None:
            fig.colorbar(image, ax=axes, label="gain in K_ss detection rate", shrink=0.9)
        fig.suptitle("Where SMA pays off: detection-rate gain over open loop", fontsize=12)
    return fig


def _setup_text(document: dict) -> str:
    c, sweep = document["config"], document["sweep"]
    grid = "; ".join(f"{k} in {v}" for k, v in sweep["grid"].items())
    points = len(document["points"])
    return (
        f"Sweep of {points} grid points x {sweep['repeats']} repeats = {points * sweep['repeats']} "
        f"campaigns ({grid}). "
        f"Base campaign: {c['structure']['dofs']}-DOF chain, {c['trial']['trials']} trials of "
        f"{c['trial']['samples']} "
        f"samples per population, damage on spring {c['damage']['spring']}, cases "
        f"{', '.join(c['control']['cases'])}, "
        f"CBSI {c['identification']['cbsi']}. Repeat r uses seed {c['trial']['seed']} + r; "
        f"detected = p < {sweep['significance']} and T > 0."
    )


def write_sweep_report(document: dict, out_dir) -> dict:
    """Write the figures and ``report.md`` of a ``sweep.json`` document into ``out_dir``.

    Returns
    -------
    dict of str to Path
        ``detection_<key>`` per numeric grid key, ``gain_heatmap`` (with an
        open loop and a closed-loop case) and ``report``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    if any(p["cases"] for p in document["points"]):
        for key in numeric_keys(document):
            files[f"detection_{key}"] = save_figure(
                detection_figure(document, key), out_dir / f"detection_{key}.png"
            )
        cases = _cases(document)
        if "open_loop" in cases and len(cases) > 1:
            files["gain_heatmap"] = save_figure(
                gain_heatmap_figure(document), out_dir / "gain_heatmap.png"
            )
    lines = [
        "# SMA damage identification: detection-power sweep",
        "",
        _setup_text(document),
        "",
        verdict_markdown(document),
        "",
        "## Detection rates",
        "",
        "Detection rate over the repeats with its 95 % Wilson interval, per diagonal element; T "
        "and T_true: means "
        "over the repeats per element (inf: no spread, a fixed structure); K error: mean "
        "identification error "
        "||K_id - K_true|| / ||K_true||.",
        "",
    ]
    lines += _table_markdown(document) + [""]
    failed = [p for p in document["points"] if p["failed"]]
    if failed:
        lines += ["Failed campaigns (left out of the rates):", ""]
        lines += [
            f"- {_settings_text(p['settings'])}: {p['failed']} ({'; '.join(p['errors'])})"
            for p in failed
        ] + [""]
    if files:
        lines += ["## Figures", ""]
        for key, path in files.items():
            title = (
                "Gain over open loop"
                if key == "gain_heatmap"
                else f"Detection rate against {key.removeprefix('detection_')}"
            )
            lines += [f"### {title}", "", f"![{title}]({path.name})", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    files["report"] = report
    return files
