"""The Markdown report of a campaign: figures, tables, the design and a verdict.

:func:`write_report` writes the PNG figures of :mod:`.figures` and
``report.md`` into a directory. Every number in the report comes from the
``results.json`` document (or is computed from it: means, ratios, the
critical ``|T|`` of p = 0.01); the verdict is generated from those numbers:

* **detected**: an element with ``p < 0.01`` and ``T > 0`` (a stiffness loss; the rules
  are :mod:`sma_nodes.core.detection`'s);
* **located**: in the grounded chain a loss of spring ``s`` lowers
  ``K_(s-1)(s-1)`` and ``K_ss`` for ``s > 1``, and ``K_11`` alone for
  ``s = 1``; the set of detected elements either equals one spring's
  signature, or the location is ambiguous;
* **how strongly**: ``T`` against ``T_true`` (``T`` on perfect
  identification). ``T / T_true >= 0.8`` is capped by the structural
  scatter, ``< 0.5`` by identification error, in between by both; an
  infinite ``T_true`` (no scatter) leaves identification error alone.
"""

import math
from pathlib import Path

import numpy as np

from ..core.detection import (
    DEFAULT_SIGNIFICANCE,
    IDENTIFICATION_CAPPED,
    SCATTER_CAPPED,
    case_detections,
    element_name,
    has_truth,
    locate,
    spring_signature,
    what_limits,
)
from .figures import era_stabilization_figure, k_diag_figure, t_statistics_figure
from .style import case_label, save_figure

__all__ = [
    "ALPHA",
    "locate_damage",
    "case_findings",
    "verdict_markdown",
    "results_table_markdown",
    "report_markdown",
    "write_report",
]

#: Significance level of a detection (the core's reading of a campaign).
ALPHA = DEFAULT_SIGNIFICANCE


def _join(items, word="and") -> str:
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + f" {word} " + items[-1]


def _t(value: float) -> str:
    if math.isnan(value):  # T_true without a ground truth
        return "n/a"
    if not math.isfinite(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.2f}"


def _p(value) -> str:
    if value is None:
        return "n/a"
    return f"{value:.4f}" if value >= 1e-3 else f"{value:.1e}"


def _pct(fraction: float, digits: int = 2) -> str:
    """A signed percentage; absurd values (identification outliers) in scientific notation."""
    value = 100 * fraction
    return f"{value:+.{digits}f} %" if abs(value) < 1e4 else f"{value:+.1e} %"


# --------------------------------------------------------------------------- location


def locate_damage(changed, dofs: int) -> dict:
    """:func:`~sma_nodes.core.detection.locate` of ``changed`` (0-based), with its ``text``.

    The text says which spring the changed elements point to, or why the
    location is ambiguous.
    """
    location = locate(changed, dofs)
    changed, springs = location["changed"], location["springs"]
    if not changed:
        return {**location, "text": "no element changed, so there is nothing to locate"}
    names = _join(element_name(i) for i in changed)
    unchanged = [i for i in range(dofs) if i not in changed]
    if location["exact"]:
        s = springs[0]
        if s == 1:
            why = (
                f"only {names} changed; a loss of spring 1 (the grounded one) lowers {names} alone"
            )
        else:
            but = f" but not {_join(element_name(i) for i in unchanged)}" if unchanged else ""
            why = f"{names} changed{but}; a loss of spring {s} lowers exactly {names}"
        return {**location, "text": f"{why}, so this **points to spring {s}**"}
    described = "; ".join(
        f"spring {s} would lower {_join(element_name(i) for i in spring_signature(s, dofs))}"
        for s in springs
    )
    only = "only " if len(changed) == 1 else ""
    return {
        **location,
        "text": (
            f"{only}{names} changed, which no single spring loss explains exactly ({described}); "
            f"the location is **ambiguous**: candidate{'s' if len(springs) > 1 else ''} "
            f"{_join((f'spring {s}' for s in springs), 'or')}"
        ),
    }


# --------------------------------------------------------------------------- findings


_LIMIT_PHRASES = {
    "identification": "T is well below T_true, so it is capped by identification error",
    "scatter": "T is close to T_true, so it is capped by the structural scatter, not by "
    "identification error",
    "both": "T is below T_true: structural scatter and identification error both limit it",
    "no_truth": "without a ground truth, what limits T is not known",
}

#: Why T_true, K_true and the K error are ``n/a``: said once in a report.
NO_TRUTH = "n/a: no ground truth from this rig"


def _limit(T: float, T_true: float, p_true) -> tuple:
    """``(kind, phrase)``: what caps ``T`` of a detected element (:func:`what_limits`)."""
    kind = what_limits(T, T_true, p_true, ALPHA)
    if kind == "identification" and not math.isfinite(T_true):
        return kind, (
            "T_true is infinite (no structural scatter), so identification error alone limits T"
        )
    if kind == "unexplained":
        return kind, (
            f"the true effective stiffness shows no significant change (p_true = {_p(p_true)}): "
            "the structures do not explain this detection"
        )
    return kind, _LIMIT_PHRASES[kind]


def case_findings(document: dict, case: str) -> dict:
    """Detection, location and strength of one case, from its numbers.

    Returns
    -------
    dict
        ``elements``: per element ``T``, ``T_true`` (floats, signed inf for
        ``null``), ``p``, ``p_true``, ``change`` (relative change of the
        identified mean); ``detected`` and ``increased`` (0-based element
        indices with ``p < ALPHA`` and ``T > 0`` / ``T < 0``);
        ``location`` (:func:`locate_damage`); ``limits`` per detected element.
    """
    reading = case_detections(document["cases"][case], ALPHA)
    elements, detected = reading["elements"], reading["detected"]
    limits = {
        i: _limit(elements[i]["T"], elements[i]["T_true"], elements[i]["p_true"]) for i in detected
    }
    return {
        "case": case,
        **reading,
        "location": locate_damage(detected, len(elements)),
        "limits": limits,
    }


def _case_paragraph(document: dict, findings: dict) -> str:
    elements, detected = findings["elements"], findings["detected"]
    label = case_label(findings["case"])
    if not detected:
        lines = [
            f"**{label}**: no damage detected (no element with p < {ALPHA} and T > 0; "
            + ", ".join(
                f"{element_name(i)} T = {_t(e['T'])}, p = {_p(e['p'])}"
                for i, e in enumerate(elements)
            )
            + ")."
        ]
    else:
        found = _join(
            f"{element_name(i)} (T = {_t(elements[i]['T'])}, p = {_p(elements[i]['p'])}, mean "
            f"{_pct(elements[i]['change'], 1)})"
            for i in detected
        )
        rest = [
            i for i in range(len(elements)) if i not in detected and i not in findings["increased"]
        ]
        unchanged = ""
        if rest:
            unchanged = "; no significant loss on " + _join(
                f"{element_name(i)} (T = {_t(elements[i]['T'])}, p = {_p(elements[i]['p'])})"
                for i in rest
            )
        lines = [f"**{label}**: damage detected on {found}{unchanged}."]
        lines.append(f"Location: {findings['location']['text']}.")
        groups = {}
        for i in detected:
            groups.setdefault(findings["limits"][i][1], []).append(i)
        strength = []
        for phrase, members in groups.items():

            def one(i):
                e = elements[i]
                ratio = (
                    f", T/T_true = {e['T'] / e['T_true']:.2f}"
                    if math.isfinite(e["T_true"]) and e["T_true"] != 0
                    else ""
                )
                return f"{element_name(i)} (T = {_t(e['T'])} vs T_true = {_t(e['T_true'])}{ratio})"

            strength.append(f"{_join(one(i) for i in members)}: {phrase}")
        lines.append("Strength: " + "; ".join(strength) + ".")
    if findings["increased"]:
        lines.append(
            "Significant *increase* (T < 0, not a stiffness loss) on "
            + _join(
                f"{element_name(i)} (T = {_t(elements[i]['T'])}, p = {_p(elements[i]['p'])})"
                for i in findings["increased"]
            )
            + "."
        )
    return " ".join(lines)


def _factor(a: float, b: float) -> str:
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return "n/a"
    return f"x{a / b:.2f}"


def _loop_comparison(document: dict, findings: dict) -> list:
    """One bullet per closed-loop case: its T against the open loop's on the detected elements."""
    if "open_loop" not in findings:
        return []
    base = findings["open_loop"]
    bullets = []
    for case, f in findings.items():
        if case == "open_loop":
            continue
        elements = sorted(set(f["detected"]) | set(base["detected"]))
        if not elements:
            bullets.append(f"**{case_label(case)} vs open loop**: damage is detected in neither.")
            continue
        parts = []
        for i in elements:
            closed, opened = f["elements"][i], base["elements"][i]
            parts.append(
                f"{element_name(i)} T = {_t(closed['T'])} vs {_t(opened['T'])} ({_factor(closed['T'], opened['T'])})"
            )
        text = f"**{case_label(case)} vs open loop**: " + "; ".join(parts) + "."
        gained = [i for i in f["detected"] if i not in base["detected"]]
        lost = [i for i in base["detected"] if i not in f["detected"]]
        if gained:
            text += f" SMA makes {_join(element_name(i) for i in gained)} significant, which the open loop does not."
        if lost:
            text += (
                f" {_join(element_name(i) for i in lost)} {'are' if len(lost) > 1 else 'is'} "
                "significant in open loop only."
            )
        finite = [
            i
            for i in elements
            if math.isfinite(f["elements"][i]["T_true"])
            and math.isfinite(base["elements"][i]["T_true"])
        ]
        infinite = [
            i
            for i in elements
            if math.isinf(f["elements"][i]["T_true"]) and math.isinf(base["elements"][i]["T_true"])
        ]
        if finite:
            same = all(
                abs(f["elements"][i]["T_true"] - base["elements"][i]["T_true"])
                <= 0.1 * abs(base["elements"][i]["T_true"])
                for i in finite
            )
            pairs = ", ".join(
                f"{element_name(i)} {_t(f['elements'][i]['T_true'])} vs {_t(base['elements'][i]['T_true'])}"
                for i in finite
            )
            if same:
                ceiling = ", ".join(
                    f"{element_name(i)} {_factor(base['elements'][i]['T_true'], base['elements'][i]['T'])}"
                    for i in finite
                )
                text += (
                    f" T_true is about the same in both loops ({pairs}): the structural scatter "
                    "sets the ceiling, so SMA "
                    f"can raise T only to about T_true, i.e. by {ceiling} over the open loop."
                )
            else:
                text += f" T_true differs between the loops ({pairs})."
        if infinite:
            text += (
                " With no structural scatter (T_true infinite on "
                f"{_join(element_name(i) for i in infinite)}), T is limited by "
                "identification error alone, and the factors above are the sensitivity enhancement SMA buys against it."
            )
        strongest = max(
            f["detected"] or elements,
            key=lambda i: (
                f["elements"][i]["T"] if math.isfinite(f["elements"][i]["T"]) else math.inf
            ),
        )
        text += (
            f" The relative change of the identified mean {element_name(strongest)} is "
            f"{_pct(f['elements'][strongest]['change'])} "
            f"against {_pct(base['elements'][strongest]['change'])} in open loop."
        )
        bullets.append(text)
    return bullets


#: Mean relative K error of a population above which its statistics are flagged.
LARGE_K_ERROR = 0.1


def _caveats(document: dict) -> list:
    """Warnings from the numbers: unstable or singular true loops, large identification errors, failures."""
    out = []
    for case, result in document["cases"].items():
        label = case_label(case)
        for pop in ("healthy", "damaged"):
            summary = result[pop]
            trials = summary.get("trials", [])
            where = f"{label}, {pop}"
            indefinite = []
            for t in trials:
                K_true = t.get("K_true")
                if K_true is not None:
                    K_true = np.asarray(K_true, float)
                    if np.linalg.eigvalsh(0.5 * (K_true + K_true.T)).min() <= 0:
                        indefinite.append(t["trial"])
            if indefinite:
                out.append(
                    f"{where}: the true effective stiffness of {len(indefinite)} of {len(trials)} "
                    "trial(s) is not positive definite "
                    f"(trial {_join(str(i) for i in indefinite)}): the loop keeps no static "
                    "stiffness there (the structure's deviation "
                    "exceeds the small stiffness SMA assigns), and its statistics are not meaningful."
                )
            error = summary.get("K_error_mean")
            if error is not None and error > LARGE_K_ERROR:
                out.append(
                    f"{where}: mean identification error {_pct(error, 1).lstrip('+')} of "
                    "||K_true||: an identification outlier "
                    "dominates this population, so its mean, std and T are not meaningful."
                )
            if summary.get("failed"):
                out.append(
                    f"{where}: {summary['failed']} of {len(trials)} trial(s) failed identification "
                    "and are left out of the statistics."
                )
            if (
                trials
                and summary.get("fallbacks", 0) * 2 >= len(trials)
                and summary.get("fallbacks", 0)
            ):
                out.append(
                    f"{where}: {summary['fallbacks']} of {len(trials)} trials are fallbacks (the "
                    "ERA modes were not confirmed at the higher orders)."
                )
    for mode, achieved in document.get("design", {}).get("achieved", {}).items():
        radius = achieved.get("spectral_radius")
        if radius is not None and radius >= 1:
            out.append(
                f"{case_label(mode)}: the designed sampled loop is unstable (spectral radius {radius:.4f})."
            )
    return out


def verdict_markdown(document: dict) -> str:
    """The ``## Verdict`` section: where, which spring, how strongly, open versus closed loop."""
    findings = {case: case_findings(document, case) for case in document["cases"]}
    damage = document.get("config", {}).get("damage")
    lines = ["## Verdict", ""]
    detected_in = [c for c, f in findings.items() if f["detected"]]
    if detected_in:
        summary = (
            f"Damage (an element with p < {ALPHA} and T > 0, i.e. a lower mean stiffness) is "
            f"detected in {_join(case_label(c) for c in detected_in)}"
        )
        missed = [c for c in findings if c not in detected_in]
        summary += f", not in {_join(case_label(c) for c in missed)}." if missed else "."
        located = {}
        for c in detected_in:
            loc = findings[c]["location"]
            key = f"spring {loc['springs'][0]}" if loc["exact"] else "ambiguous"
            located.setdefault(key, []).append(case_label(c))
        summary += (
            " Location: "
            + "; ".join(f"{key} in {_join(cases)}" for key, cases in located.items())
            + "."
        )
        if damage:
            exact = {
                findings[c]["location"]["springs"][0]
                for c in detected_in
                if findings[c]["location"]["exact"]
            }
            if exact == {damage["spring"]}:
                summary += (
                    f" This matches the injected damage ({100 * damage['fraction']:g} % loss of "
                    f"spring {damage['spring']})."
                )
            elif exact:
                summary += (
                    f" The injected damage was a {100 * damage['fraction']:g} % loss of spring "
                    f"{damage['spring']}."
                )
    else:
        summary = f"No damage is detected in any case (no element with p < {ALPHA} and T > 0)."
        if damage:
            summary += f" The injected damage was a {100 * damage['fraction']:g} % loss of spring {damage['spring']}."
    lines += [summary, ""]
    lines += ["### Per case", ""]
    lines += [f"- {_case_paragraph(document, f)}" for f in findings.values()]
    caveats = _caveats(document)
    if caveats:
        lines += ["", "### Caveats", ""]
        lines += [f"- {c}" for c in caveats]
    comparison = _loop_comparison(document, findings)
    if comparison:
        lines += ["", "### Open loop versus closed loop", ""]
        lines += [f"- {b}" for b in comparison]
    lines += [
        "",
        f"*Rules:* detected = p < {ALPHA} and T > 0. A loss of spring s lowers K(s-1)(s-1) and Kss "
        "for s > 1, and K11 alone "
        f"for s = 1. T/T_true >= {SCATTER_CAPPED} counts as capped by the structural scatter, < "
        f"{IDENTIFICATION_CAPPED} as capped "
        "by identification error.",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- tables


def results_table_markdown(document: dict) -> str:
    """The results table of :func:`~sma_nodes.report.table.results_table`, in Markdown, plus the relative change."""
    lines = [
        "| case | element | healthy mean (std), N/m | damaged mean (std), N/m | change | T | "
        "T_true | p | fallbacks h/d |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for case, result in document["cases"].items():
        healthy = np.asarray(result["healthy"]["K_diag"], float)
        damaged = np.asarray(result["damaged"]["K_diag"], float)
        for i in range(healthy.shape[1]):
            h, d = healthy[:, i], damaged[:, i]
            fallbacks = (
                f"{result['healthy']['fallbacks']}/{result['damaged']['fallbacks']}"
                if i == 0
                else ""
            )
            T = "inf" if result["T"][i] is None else f"{result['T'][i]:.2f}"
            T_true = (
                "n/a"
                if not has_truth(result["healthy"], result["damaged"])
                else "inf"
                if result["T_true"][i] is None
                else f"{result['T_true'][i]:.2f}"
            )
            lines.append(
                f"| {case_label(case) if i == 0 else ''} | {element_name(i)} | {h.mean():.4f} ({h.std(ddof=1):.4f}) | "
                f"{d.mean():.4f} ({d.std(ddof=1):.4f}) | {_pct((d.mean() - h.mean()) / h.mean())} "
                f"| {T} | {T_true} | {_p(result['p'][i])} | {fallbacks} |"
            )
    return "\n".join(lines)


def _matrix(a, digits=4) -> str:
    a = np.atleast_2d(np.asarray(a, float))
    cells = [[f"{v:.{digits}f}" for v in row] for row in a]
    width = max(len(c) for row in cells for c in row)
    return "\n".join("  ".join(c.rjust(width) for c in row) for row in cells)


def _matrix_block(title: str, a, digits=4) -> list:
    return [f"{title}", "", "```", _matrix(a, digits), "```", ""]


def _design_section(document: dict) -> list:
    design = document.get("design")
    if not design:
        return []
    config = document.get("config", {})
    gamma = config.get("control", {}).get("target_stiffness_fraction")
    population = design.get("population", {})
    used = len(population.get("K_diag", []))
    lines = ["## Design", ""]
    lines.append(
        f"Averaged identified healthy open-loop model, from {used} design trials "
        f"({population.get('fallbacks', 0)} fallbacks, {population.get('failed', 0)} failed); units kg, N s/m, N/m."
    )
    lines.append("")
    for name in ("M", "D", "K"):
        lines += _matrix_block(f"**{name}**", design[name])
    K = np.asarray(design["K"], float)
    D = np.asarray(design["D"], float)
    for mode, gain in design.get("gains", {}).items():
        achieved = design.get("achieved", {}).get(mode, {})
        lines += [f"### {case_label(mode)}", ""]
        shape = np.shape(gain)
        what = "F = [F1, F2] on [z; z']" if mode == "full_state" else "F = F1 on z"
        lines += _matrix_block(f"Gain {what} ({shape[0]} x {shape[1]}) of u = u_c - F y:", gain)
        if gamma is not None:
            lines += _matrix_block(f"Target stiffness gamma K (gamma = {gamma:g}), N/m:", gamma * K)
        if "K" in achieved:
            lines += _matrix_block(
                "Achieved effective stiffness of the sampled loop (identified exactly), N/m:",
                achieved["K"],
            )
        if mode == "full_state" and gamma is not None and "D" in achieved:
            lines += _matrix_block("Target damping sqrt(gamma) D, N s/m:", math.sqrt(gamma) * D)
        if "D" in achieved:
            lines += _matrix_block("Achieved effective damping, N s/m:", achieved["D"])
        if "M" in achieved:
            lines += _matrix_block("Achieved effective mass, kg:", achieved["M"])
        facts = []
        if "stiffness_error" in achieved:
            facts.append(
                f"stiffness error max|K_achieved - gamma K| / max|gamma K| = {achieved['stiffness_error']:.2e}"
            )
        if mode == "full_state" and gamma is not None and "D" in achieved:
            target = math.sqrt(gamma) * D
            facts.append(
                "damping error max|D_achieved - sqrt(gamma) D| / max|sqrt(gamma) D| = "
                f"{np.abs(np.asarray(achieved['D']) - target).max() / np.abs(target).max():.2e}"
            )
        if "spectral_radius" in achieved:
            stable = "stable" if achieved["spectral_radius"] < 1 else "UNSTABLE"
            facts.append(
                f"spectral radius of the sampled closed loop = {achieved['spectral_radius']:.4f} ({stable})"
            )
        lines += [f"- {f}" for f in facts] + [""]
    return lines


def _quality_section(document: dict) -> list:
    lines = [
        "## Identification quality",
        "",
        "Fallback: the two higher ERA orders did not confirm every mode, the unconfirmed minimal-order model was used. "
        "Failed: the trial could not be identified and is left out of the statistics. "
        "K error: mean over the identified trials of ||K_id - K_true||_F / ||K_true||_F (K_true: "
        "the true effective stiffness).",
        "",
        "| case | population | trials | identified | fallbacks | failed | mean K error |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    populations = []
    if "population" in document.get("design", {}):
        populations.append(
            ("design (open loop)", "healthy design", document["design"]["population"])
        )
    for case, result in document["cases"].items():
        for pop in ("healthy", "damaged"):
            populations.append((case_label(case), pop, result[pop]))
    notes = {}
    for case, pop, summary in populations:
        trials = summary.get("trials", [])
        error = summary.get("K_error_mean")
        error_text = (
            "n/a"
            if error is None
            else (f"{100 * error:.3f} %" if error < 100 else f"{100 * error:.1e} %")
        )
        lines.append(
            f"| {case} | {pop} | {len(trials)} | {len(summary['K_diag'])} | {summary['fallbacks']} "
            f"| {summary['failed']} | {error_text} |"
        )
        for t in trials:
            if t.get("quality") == "failed" and t.get("note"):
                notes.setdefault(t["note"], []).append(f"{case} {pop} trial {t['trial']}")
    if notes:
        lines += ["", "Failed trials:", ""]
        lines += [f"- {note}: {_join(where)}" for note, where in notes.items()]
    noise = {case: r["noise"] for case, r in document["cases"].items() if "noise" in r}
    if noise:
        lines += [
            "",
            "Absolute noise stds per case (measurement on [z; z'], process on each actuator):",
            "",
        ]
        for case, n in noise.items():
            meas = ", ".join(f"{v:.2e}" for v in n.get("measurement_std", []))
            proc = ", ".join(f"{v:.2e}" for v in n.get("process_std", []))
            lines.append(f"- {case_label(case)}: measurement [{meas}], process [{proc}]")
    return lines + [""]


def _cbsi_variants_section(document: dict) -> list:
    """What K11 does in each closed-loop case under each CBSI variant (same ERA models)."""
    used = document.get("config", {}).get("identification", {}).get("cbsi", "general")
    lines = []
    for case, result in document["cases"].items():
        variants = result.get("cbsi_variants")
        if case == "open_loop" or not variants:
            continue
        parts = []
        truth = (
            f"{np.asarray(result['healthy']['K_diag_true'], float)[:, 0].mean():.4f}"
            if has_truth(result["healthy"])
            else "n/a"
        )
        for name, stats in variants.items():
            healthy = np.asarray(result["healthy"]["K_diag_by_cbsi"][name], float)[:, 0]
            damaged = np.asarray(result["damaged"]["K_diag_by_cbsi"][name], float)[:, 0]
            T, p = stats["T"][0], stats["p"][0]
            signed = math.inf if T is None else T
            does = "changes significantly" if p < ALPHA else "is unchanged"
            change = _pct((damaged.mean() - healthy.mean()) / healthy.mean())
            label = f"{name} (used)" if name == used else name
            parts.append(
                f"{label}: K11 {does} (T = {_t(signed)}, "
                f"p = {_p(p)}, healthy mean {healthy.mean():.4f} N/m against a true "
                f"{truth}, damaged mean change {change})"
            )
        missing = [
            name for name in result["healthy"].get("K_diag_by_cbsi", {}) if name not in variants
        ]
        if missing:
            parts.append(f"{_join(missing)}: fewer than two trials per population were extracted")
        lines.append(f"- **{case_label(case)}**: " + "; ".join(parts) + ".")
    if not lines:
        return []
    return (
        [
            "## K11 under each CBSI variant",
            "",
            "The same ERA model of every trial, turned into M, D, K by the general CBSI (any "
            "damping) and by the classical normal-mode CBSI (proportional damping assumed). The "
            "damage does not act on K11, so a significant K11 change is the variant's misreading "
            "of the loop's damping.",
            "",
        ]
        + lines
        + [""]
    )


def _setup_paragraph(document: dict) -> str:
    c = document.get("config")
    if not c:
        return ""
    s, sensors, trial, damage, control, ident = (
        c.get(k, {})
        for k in ("structure", "sensors", "trial", "damage", "control", "identification")
    )
    parts = [
        f"{s.get('dofs')}-DOF grounded chain, masses {s.get('mass')} kg, springs {s.get('stiffness')} N/m "
        + (
            "(one fixed structure, no scatter)"
            if s.get("scatter") == "fixed"
            else f"(per-trial scatter, std {s.get('stiffness_std')} N/m)"
        )
        + f", D = {s.get('damping_alpha')} M + {s.get('damping_beta')} K",
        f"sampled at {sensors.get('rate_hz')} Hz, measurement noise {100 * sensors.get('measurement_noise', 0):g} % "
        f"({sensors.get('noise_reference')}), process noise {100 * sensors.get('process_noise', 0):g} %",
        f"{trial.get('trials')} trials of {trial.get('samples')} samples per population, seed {trial.get('seed')}",
        f"damage: {100 * damage.get('fraction', 0):g} % loss of spring {damage.get('spring')}",
        f"SMA target gamma = {control.get('target_stiffness_fraction')}",
        f"OKID p = {ident.get('observer_order')}, ERA {ident.get('hankel_rows')}x{ident.get('hankel_cols')} blocks, "
        f"method {ident.get('era_method')}, validation orders {ident.get('validation_orders')}",
    ]
    text = "Setup: " + "; ".join(parts) + "."
    if "wall_time_s" in document:
        text += f" Campaign wall time {document['wall_time_s']:.1f} s."
    return text


def _era_section(example: dict, link: str) -> list:
    orders = sorted(int(k) for k in example["orders"])
    true_order = example["true_order"]
    sv = example["singular_values"]
    lines = ["### ERA stabilization (one trial)", ""]
    source = example.get("source")
    text = (
        f"ERA realizations of order {orders[0]} to {orders[-1]} from one Hankel "
        f"SVD{f' of {source}' if source else ''}. "
        "A mode is stable (filled) when it is matched at the next order (kind, eigenvalue, MAC, "
        "residue, as in the robust ERA)."
    )
    if len(sv) > true_order:
        text += (
            " The Hankel singular values drop by a factor "
            f"{sv[true_order - 1] / sv[true_order]:.3g} after the minimal order {true_order}."
        )
    truth = example.get("true_frequencies_hz")
    if truth:
        text += " True natural frequencies: " + ", ".join(f"{f:.4f} Hz" for f in truth) + "."
    lines += [text, "", f"![ERA stabilization diagram]({link})", ""]
    return lines


def _without_truth(document: dict) -> bool:
    """Whether some case of ``document`` has no ground truth (its T_true, K error are n/a)."""
    return not all(
        has_truth(result["healthy"], result["damaged"]) for result in document["cases"].values()
    )


def report_markdown(document: dict, figures: dict, era_example=None) -> str:
    """The text of ``report.md``; ``figures`` maps figure keys to relative links."""
    lines = ["# SMA damage identification: campaign report", ""]
    setup = _setup_paragraph(document)
    if setup:
        lines += [setup, ""]
    lines += [verdict_markdown(document), ""]
    lines += _cbsi_variants_section(document)
    lines += [
        "## Results",
        "",
        "Identified stiffness diagonal, healthy and damaged populations; T > 0 means a lower damaged mean. "
        "T_true is the same statistic on the true effective stiffness (perfect identification); inf: no spread"
        + (f"; {NO_TRUTH}." if _without_truth(document) else "."),
        "",
    ]
    lines += [results_table_markdown(document), ""]
    lines += ["## Figures", ""]
    for case in document["cases"]:
        key = f"k_diag_{case}"
        if key in figures:
            lines += [
                f"### {case_label(case)}: identified diagonal stiffness",
                "",
                f"![{case_label(case)}: identified K_ii per trial]({figures[key]})",
                "",
            ]
    if "t_statistics" in figures:
        lines += [
            "### Test statistic per element",
            "",
            f"Bars: T of the identified stiffness; diamonds: T_true; dashed: |T| of a two-sided p = {ALPHA}.",
            "",
            f"![T per element and case]({figures['t_statistics']})",
            "",
        ]
    if era_example is not None and "era_stabilization" in figures:
        lines += _era_section(era_example, figures["era_stabilization"])
    lines += _design_section(document)
    lines += _quality_section(document)
    return "\n".join(lines).rstrip() + "\n"


def write_report(document: dict, out_dir, era_example=None) -> dict:
    """Write the figures and ``report.md`` of a results document into ``out_dir``.

    Parameters
    ----------
    document : dict
        The ``results.json`` document of :func:`~sma_nodes.core.campaign.run_campaign`.
    out_dir : path
        Created if missing.
    era_example : dict, optional
        From :func:`~sma_nodes.core.stabilization.era_example_from_record`; the
        stabilization diagram is skipped without it.

    Returns
    -------
    dict of str to Path
        ``k_diag_<case>``, ``t_statistics``, ``era_stabilization`` (if
        drawn) and ``report``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    for case in document["cases"]:
        files[f"k_diag_{case}"] = save_figure(
            k_diag_figure(document, case), out_dir / f"k_diag_{case}.png"
        )
    files["t_statistics"] = save_figure(t_statistics_figure(document), out_dir / "t_statistics.png")
    if era_example is not None:
        files["era_stabilization"] = save_figure(
            era_stabilization_figure(era_example), out_dir / "era_stabilization.png"
        )
    text = report_markdown(document, {key: path.name for key, path in files.items()}, era_example)
    report = out_dir / "report.md"
    report.write_text(text)
    files["report"] = report
    return files
