"""The findings of a detection-power sweep (``sweep.json``): where SMA pays off over the open
loop, where not and why, and the false alarms; the sweep report (:mod:`sma_nodes.report.sweep`)
writes them out.
"""

import math
from typing import Any

from scipy.stats import binom

from ..statistics.detection import LARGE_K_ERROR, spring_signature, what_limits
from .sweep import wilson_interval

__all__ = ["point_setting", "sweep_findings"]


def point_setting(document: dict, point: dict, dotted: str) -> Any:
    """A campaign key at a point: the grid's value, else the base config's."""
    if dotted in point["settings"]:
        return point["settings"][dotted]
    section, key = dotted.split(".", 1)
    return document["config"][section][key]


def _limit(T, T_true) -> str:
    """What limits an open-loop T mean (``None``: infinite), by :func:`what_limits`."""
    return what_limits(math.inf if T is None else T, math.inf if T_true is None else T_true)


def sweep_findings(document: dict) -> dict:
    """Where SMA pays off, where not and why, and the false alarms, from ``sweep.json``.

    Returns
    -------
    dict
        ``comparisons``: one entry per damaged point and closed-loop case with
        ``settings``, ``case``, ``element`` (0-based ``K_ss``), the closed and
        open rates and intervals, ``gain``, ``verdict`` (``pays_off``,
        ``breakdown``, ``worse``, ``saturated``, ``undetected`` or ``unclear``), ``limit``
        (see :func:`_limit`) and the open-loop ``T``/``T_true`` means;
        ``false_alarms``: elements the damage does not lower (every element
        at fraction 0) whose interval lies above the significance level;
        ``chance_alarms``: how many of those to expect by chance alone over
        all the elements tested (a detection needs p < significance on the
        side T > 0, so its chance per campaign is half the significance).
    """
    significance = document["sweep"]["significance"]
    cases = list(document["config"]["control"]["cases"])
    comparisons, false_alarms = [], []
    chance = 0.0
    for point in document["points"]:
        if not point["cases"]:
            continue
        dofs = len(next(iter(point["cases"].values()))["detection_rate"])
        fraction = point_setting(document, point, "damage.fraction")
        spring = point_setting(document, point, "damage.spring")
        lowered = set(spring_signature(spring, dofs)) if fraction > 0 else set()
        flagged = _flagged_from(point["repeats"], significance)
        for case, result in point["cases"].items():
            for i in range(dofs):
                if i in lowered:
                    continue
                chance += float(binom.sf(flagged - 1, point["repeats"], significance / 2))
                if result["detection_ci"][i][0] > significance:
                    false_alarms.append(
                        {
                            "settings": point["settings"],
                            "case": case,
                            "element": i,
                            "rate": result["detection_rate"][i],
                            "ci": result["detection_ci"][i],
                        }
                    )
        if fraction <= 0 or "open_loop" not in point["cases"]:
            continue
        element = spring - 1
        base = point["cases"]["open_loop"]
        for case in cases:
            if case == "open_loop" or case not in point["cases"]:
                continue
            closed = point["cases"][case]
            rate, base_rate = closed["detection_rate"][element], base["detection_rate"][element]
            ci, base_ci = closed["detection_ci"][element], base["detection_ci"][element]
            if ci[0] > base_ci[1]:
                verdict = "pays_off"
            elif (closed["K_error_mean"] or 0) > LARGE_K_ERROR:
                verdict = "breakdown"
            elif ci[1] < base_ci[0]:
                verdict = "worse"
            elif rate == base_rate == 1:
                verdict = "saturated"
            elif rate == base_rate == 0:
                verdict = "undetected"
            else:
                verdict = "unclear"
            comparisons.append(
                {
                    "settings": point["settings"],
                    "case": case,
                    "element": element,
                    "rate": rate,
                    "ci": ci,
                    "open_rate": base_rate,
                    "open_ci": base_ci,
                    "gain": rate - base_rate,
                    "K_error": closed["K_error_mean"],
                    "verdict": verdict,
                    "limit": _limit(base["T_mean"][element], base["T_true_mean"][element]),
                    "open_T": base["T_mean"][element],
                    "open_T_true": base["T_true_mean"][element],
                    "T": closed["T_mean"][element],
                    "T_true": closed["T_true_mean"][element],
                }
            )
    return {
        "comparisons": comparisons,
        "false_alarms": false_alarms,
        "chance_alarms": chance,
        "significance": significance,
    }


def _flagged_from(repeats: int, significance: float) -> int:
    """Fewest detections of ``repeats`` whose Wilson interval lies above ``significance``."""
    return next(
        (k for k in range(repeats + 1) if wilson_interval(k, repeats)[0] > significance),
        repeats + 1,
    )
