"""The campaign report's findings and verdict, generated from the ``results.json`` numbers.

Every number in the report comes from the
``results.json`` document (or is computed from it: means, ratios, the
critical ``|T|`` of p = 0.01); the verdict is generated from those numbers:

* **detected**: an element with ``p < 0.01`` and ``T > 0`` (a stiffness loss; the rules
  are :mod:`sma_nodes.core.statistics.detection`'s);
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

import numpy as np

from ..core.statistics.detection import (
    DEFAULT_SIGNIFICANCE,
    IDENTIFICATION_CAPPED,
    LARGE_K_ERROR,
    SCATTER_CAPPED,
    case_detections,
    element_name,
    locate,
    spring_signature,
    what_limits,
)
from .style import case_label
from .wording import join_words, p_text, percent_text, t_text

__all__ = [
    "ALPHA",
    "NO_TRUTH",
    "locate_damage",
    "case_findings",
    "verdict_markdown",
]

#: Significance level of a detection (the core's reading of a campaign).
ALPHA = DEFAULT_SIGNIFICANCE


# --------------------------------------------------------------------------- location


def locate_damage(changed, dofs: int) -> dict:
    """:func:`~sma_nodes.core.statistics.detection.locate` of ``changed`` (0-based), with its ``text``.

    The text says which spring the changed elements point to, or why the
    location is ambiguous.
    """
    location = locate(changed, dofs)
    changed, springs = location["changed"], location["springs"]
    if not changed:
        return {**location, "text": "no element changed, so there is nothing to locate"}
    names = join_words(element_name(i) for i in changed)
    unchanged = [i for i in range(dofs) if i not in changed]
    if location["exact"]:
        s = springs[0]
        if s == 1:
            why = (
                f"only {names} changed; a loss of spring 1 (the grounded one) lowers {names} alone"
            )
        else:
            but = f" but not {join_words(element_name(i) for i in unchanged)}" if unchanged else ""
            why = f"{names} changed{but}; a loss of spring {s} lowers exactly {names}"
        return {**location, "text": f"{why}, so this **points to spring {s}**"}
    described = "; ".join(
        f"spring {s} would lower {join_words(element_name(i) for i in spring_signature(s, dofs))}"
        for s in springs
    )
    only = "only " if len(changed) == 1 else ""
    return {
        **location,
        "text": (
            f"{only}{names} changed, which no single spring loss explains exactly ({described}); "
            f"the location is **ambiguous**: candidate{'s' if len(springs) > 1 else ''} "
            f"{join_words((f'spring {s}' for s in springs), 'or')}"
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
            f"the true effective stiffness shows no significant change (p_true = {p_text(p_true)}): "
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
                f"{element_name(i)} T = {t_text(e['T'])}, p = {p_text(e['p'])}"
                for i, e in enumerate(elements)
            )
            + ")."
        ]
    else:
        found = join_words(
            f"{element_name(i)} (T = {t_text(elements[i]['T'])}, p = {p_text(elements[i]['p'])}, mean "
            f"{percent_text(elements[i]['change'], 1)})"
            for i in detected
        )
        rest = [
            i for i in range(len(elements)) if i not in detected and i not in findings["increased"]
        ]
        unchanged = ""
        if rest:
            unchanged = "; no significant loss on " + join_words(
                f"{element_name(i)} (T = {t_text(elements[i]['T'])}, p = {p_text(elements[i]['p'])})"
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
                return f"{element_name(i)} (T = {t_text(e['T'])} vs T_true = {t_text(e['T_true'])}{ratio})"

            strength.append(f"{join_words(one(i) for i in members)}: {phrase}")
        lines.append("Strength: " + "; ".join(strength) + ".")
    if findings["increased"]:
        lines.append(
            "Significant *increase* (T < 0, not a stiffness loss) on "
            + join_words(
                f"{element_name(i)} (T = {t_text(elements[i]['T'])}, p = {p_text(elements[i]['p'])})"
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
                f"{element_name(i)} T = {t_text(closed['T'])} vs {t_text(opened['T'])} "
                f"({_factor(closed['T'], opened['T'])})"
            )
        text = f"**{case_label(case)} vs open loop**: " + "; ".join(parts) + "."
        gained = [i for i in f["detected"] if i not in base["detected"]]
        lost = [i for i in base["detected"] if i not in f["detected"]]
        if gained:
            text += (
                f" SMA makes {join_words(element_name(i) for i in gained)} significant, "
                "which the open loop does not."
            )
        if lost:
            text += (
                f" {join_words(element_name(i) for i in lost)} {'are' if len(lost) > 1 else 'is'} "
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
                f"{element_name(i)} {t_text(f['elements'][i]['T_true'])} vs {t_text(base['elements'][i]['T_true'])}"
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
                f"{join_words(element_name(i) for i in infinite)}), T is limited by "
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
            f"{percent_text(f['elements'][strongest]['change'])} "
            f"against {percent_text(base['elements'][strongest]['change'])} in open loop."
        )
        bullets.append(text)
    return bullets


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
                    f"(trial {join_words(str(i) for i in indefinite)}): the loop keeps no static "
                    "stiffness there (the structure's deviation "
                    "exceeds the small stiffness SMA assigns), and its statistics are not meaningful."
                )
            error = summary.get("K_error_mean")
            if error is not None and error > LARGE_K_ERROR:
                out.append(
                    f"{where}: mean identification error {percent_text(error, 1).lstrip('+')} of "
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
            f"detected in {join_words(case_label(c) for c in detected_in)}"
        )
        missed = [c for c in findings if c not in detected_in]
        summary += f", not in {join_words(case_label(c) for c in missed)}." if missed else "."
        located = {}
        for c in detected_in:
            loc = findings[c]["location"]
            key = f"spring {loc['springs'][0]}" if loc["exact"] else "ambiguous"
            located.setdefault(key, []).append(case_label(c))
        summary += (
            " Location: "
            + "; ".join(f"{key} in {join_words(cases)}" for key, cases in located.items())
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
