"""How a campaign's results are read: element names, signed T, detection and location.

The one home of these rules for the campaign report, the sweep and the POD
analysis, beside :mod:`.results`, which writes the document they read:

* the diagonal stiffness elements are named ``K11``, ``K22``, ...;
* a ``null`` T of ``results.json`` is an infinite T (no spread, as for one
  fixed structure), signed by the difference of the population means;
* an element is **detected** when ``p < significance`` and ``T > 0`` (a
  stiffness loss), **increased** when ``p < significance`` and ``T < 0``;
* in the grounded chain a loss of spring ``s`` lowers ``K_(s-1)(s-1)`` and
  ``K_ss`` for ``s > 1`` and ``K_11`` alone for ``s = 1``; the detected set
  locates the damage when it equals one spring's signature;
* what limits a T: ``T`` against ``T_true`` (T on perfect identification).
  ``T / T_true >= 0.8`` is capped by the structural scatter, ``< 0.5`` by
  identification error, in between by both; an infinite ``T_true`` (no
  scatter) leaves identification error alone (:func:`what_limits`);
* a case without a ground truth (a rig that publishes none: a population's
  ``K_diag_true`` is ``null``, see :func:`has_truth`) has ``T_true`` NaN
  (``n/a``), and what limits its T is ``no_truth``.
"""

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DEFAULT_SIGNIFICANCE",
    "element_name",
    "signed_t",
    "has_truth",
    "true_t",
    "detected_elements",
    "VERDICTS",
    "element_verdicts",
    "case_elements",
    "case_detections",
    "spring_signature",
    "locate",
    "SCATTER_CAPPED",
    "IDENTIFICATION_CAPPED",
    "LARGE_K_ERROR",
    "what_limits",
]

#: Significance of a detection where no sweep or POD setting gives one (the campaign report).
#: A campaign config holds no significance: the level is a reading of the results, not a
#: setting of the experiment, so it is not part of ``results.json`` or a campaign's hash.
DEFAULT_SIGNIFICANCE = 0.01


def element_name(index: int) -> str:
    """The name of 0-based diagonal element ``index``: ``K11``, ``K22``, ..."""
    return f"K{index + 1}{index + 1}"


def signed_t(values: Sequence[float | None], healthy: ArrayLike, damaged: ArrayLike) -> np.ndarray:
    """A document's T list as floats; ``null`` (infinite) signed by the mean difference.

    Parameters
    ----------
    values : list of float or None
        ``T`` (or ``T_true``) of one case, one per element.
    healthy, damaged : array_like, shape (trials, elements)
        The populations' ``K_diag`` (or ``K_diag_true``) rows.

    Returns
    -------
    ndarray
        ``values`` with every ``None`` replaced by ``+inf`` where the healthy
        mean is not below the damaged one (a loss or no difference) and ``-inf``
        where it is.
    """
    finite = np.array([np.nan if v is None else v for v in values], float)
    if not np.isnan(finite).any():
        return finite
    difference = np.mean(np.asarray(healthy, float), axis=0) - np.mean(
        np.asarray(damaged, float), axis=0
    )
    return np.where(np.isnan(finite), np.where(difference < 0, -np.inf, np.inf), finite)


def has_truth(*summaries: dict) -> bool:
    """Whether every identified trial of these population summaries had a ground truth."""
    return all(summary["K_diag_true"] is not None for summary in summaries)


def true_t(result: dict) -> np.ndarray:
    """``T_true`` of one case's ``results.json`` entry as :func:`signed_t` floats; NaN for
    every element when the case has no ground truth (:func:`has_truth`)."""
    healthy, damaged = result["healthy"], result["damaged"]
    if not has_truth(healthy, damaged):
        return np.full(len(result["T_true"]), np.nan)
    return signed_t(result["T_true"], healthy["K_diag_true"], damaged["K_diag_true"])


def _p_values(p) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in p], float)


def detected_elements(
    p: Sequence[float | None], T: ArrayLike, significance: float, increase: bool = False
) -> np.ndarray:
    """Per element whether ``p < significance`` and ``T > 0`` (``T < 0`` with ``increase``).

    A ``None`` p never counts.
    """
    T = np.asarray(T, float)
    with np.errstate(invalid="ignore"):
        significant = _p_values(p) < significance
    return significant & ((T < 0) if increase else (T > 0))


#: What a reading says of one element: a loss found, a rise found, or neither (the words of the
#: campaign report, the sweep, the POD and the identifier's live damage report alike).
VERDICTS = ("detected", "increased", "unchanged")


def element_verdicts(
    p: Sequence[float | None], T: ArrayLike, significance: float = DEFAULT_SIGNIFICANCE
) -> list[str]:
    """Per element its :data:`VERDICTS` word, by :func:`detected_elements`."""
    detected = detected_elements(p, T, significance)
    increased = detected_elements(p, T, significance, increase=True)
    return [
        "detected" if loss else "increased" if rise else "unchanged"
        for loss, rise in zip(detected, increased)
    ]


def case_elements(result: dict) -> list:
    """Per element of one case's ``results.json`` entry: ``T``, ``T_true``, ``p``, ``p_true``, ``change``.

    ``T`` and ``T_true`` are :func:`signed_t` floats; ``change`` is the relative
    change of the identified mean, damaged against healthy.
    """
    healthy, damaged = result["healthy"], result["damaged"]
    T = signed_t(result["T"], healthy["K_diag"], damaged["K_diag"])
    T_true = true_t(result)
    mean_h = np.asarray(healthy["K_diag"], float).mean(axis=0)
    mean_d = np.asarray(damaged["K_diag"], float).mean(axis=0)
    p_true = result.get("p_true", [None] * len(T))
    return [
        {
            "T": float(T[i]),
            "T_true": float(T_true[i]),
            "p": result["p"][i],
            "p_true": p_true[i],
            "change": float((mean_d[i] - mean_h[i]) / mean_h[i]),
        }
        for i in range(len(T))
    ]


def case_detections(result: dict, significance: float) -> dict:
    """Detected, increased and located elements of one case's ``results.json`` entry.

    Returns
    -------
    dict
        ``elements`` (:func:`case_elements`); ``detected`` and ``increased``
        (0-based indices, see :func:`detected_elements`); ``location``
        (:func:`locate` of the detected elements).
    """
    elements = case_elements(result)
    T = [e["T"] for e in elements]
    detected = np.flatnonzero(detected_elements(result["p"], T, significance)).tolist()
    increased = np.flatnonzero(
        detected_elements(result["p"], T, significance, increase=True)
    ).tolist()
    return {
        "elements": elements,
        "detected": detected,
        "increased": increased,
        "location": locate(detected, len(elements)),
    }


def spring_signature(spring: int, dofs: int) -> tuple:
    """0-based diagonal elements a loss of ``spring`` (1-based) lowers in the grounded chain."""
    if not 1 <= spring <= dofs:
        raise ValueError(f"spring must be in 1..{dofs}, got {spring}")
    return (0,) if spring == 1 else (spring - 2, spring - 1)


def locate(changed: Iterable[int], dofs: int) -> dict:
    """Which single spring loss explains the lowered diagonal elements ``changed`` (0-based).

    Returns
    -------
    dict
        ``{"changed": [...], "springs": [...], "exact": bool}``: ``exact``
        when one spring's signature equals ``changed`` (``springs`` is that
        spring); otherwise ``springs`` are the candidates, the springs acting
        on a changed element.
    """
    changed = sorted({int(i) for i in changed})
    exact = [s for s in range(1, dofs + 1) if sorted(spring_signature(s, dofs)) == changed]
    if exact or not changed:
        return {"changed": changed, "springs": exact, "exact": bool(exact)}
    candidates = [s for s in range(1, dofs + 1) if set(spring_signature(s, dofs)) & set(changed)]
    return {"changed": changed, "springs": candidates, "exact": False}


#: ``T / T_true`` at or above which T counts as capped by the structural scatter.
SCATTER_CAPPED = 0.8
#: ``T / T_true`` below which T counts as capped by identification error.
IDENTIFICATION_CAPPED = 0.5
#: Mean relative K error of a population above which its statistics are flagged (an
#: identification breakdown: its T says nothing about the damage).
LARGE_K_ERROR = 0.1


def what_limits(
    T: float,
    T_true: float,
    p_true: float | None = None,
    significance: float = DEFAULT_SIGNIFICANCE,
) -> str:
    """What caps ``T``: ``identification``, ``scatter``, ``both``, ``unexplained`` or ``no_truth``.

    ``T`` and ``T_true`` are floats (infinite where the document holds ``null``,
    NaN without a ground truth: ``no_truth``). An infinite ``T_true`` (no structural scatter) leaves ``identification``;
    a ``p_true`` at or above ``significance`` (the true stiffness does not
    change significantly) is ``unexplained``; an infinite ``T`` against a finite
    ``T_true``, or a ``T_true <= 0``, is ``both``; else the ratio decides.
    """
    if math.isnan(T_true):
        return "no_truth"
    if not math.isfinite(T_true):
        return "identification"
    if p_true is not None and p_true >= significance:
        return "unexplained"
    if not math.isfinite(T) or T_true <= 0:
        return "both"
    ratio = T / T_true
    if ratio >= SCATTER_CAPPED:
        return "scatter"
    return "identification" if ratio < IDENTIFICATION_CAPPED else "both"
