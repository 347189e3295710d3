"""Trial results, population summaries, the design model and the ``results.json`` document.

The one home of these for every caller: the offline campaign
(:mod:`sma_nodes.core.experiment.offline_campaign`), the identifier node, the graph campaign
driver and the offline re-identification of bags. Trials are always taken in
trial-index order (:attr:`TrialResult.trial`), whatever order they were
identified, stored or recorded in. So the same trials give the same numbers
bit for bit in one process, and on one machine with the same libraries and
BLAS kernels; elsewhere (another CPU, another OpenBLAS kernel set) they agree
to the bounds of ``docs/reproducibility.md`` (identified matrices to 1e-9 of
their norm, T to 1e-7), because floating-point sums round differently there.
"""

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..control.design import GainDesign, closed_loop, effective_structure
from ..control.layout_design import LayoutDesign
from ..control.layout_loops import sensed_structure
from ..dynamics.controller import FEEDBACK_MODES, FeedbackLaw, feedback_outputs
from ..dynamics.statespace import sampled_structure
from ..dynamics.structure import Structure
from ..identification.cbsi import CBSI_METHODS, SecondOrderModel
from ..identification.identify import identify, stiffness_by_cbsi
from ..statistics.detection import has_truth
from ..statistics.pooled_t import pooled_t
from ..support.errors import SmaError
from .config import CampaignConfig
from .trial_setup import identification_settings, noise_levels

__all__ = [
    "TrialResult",
    "evaluate_trial",
    "true_effective_structure",
    "by_index",
    "population_summary",
    "compare_populations",
    "comparable",
    "average_model",
    "design_record",
    "design_summary",
    "case_entry",
    "build_document",
]


@dataclass(frozen=True)
class TrialResult:
    """Identified and true effective structure of one trial.

    ``M``, ``D`` and ``K`` are None when the identification failed (quality
    ``failed``); ``K_true`` is None when the plant gave no (usable) ground truth.
    """

    trial: int
    quality: str
    note: str
    M: np.ndarray | None
    D: np.ndarray | None
    K: np.ndarray | None
    K_true: np.ndarray | None
    simulation: str = "stepper"  # how the trial was simulated: block or stepper
    #: identified K diagonal under each CBSI variant (None: that variant failed; the whole
    #: dict None: not computed, as for a failed trial)
    K_diag_by_cbsi: dict | None = None

    @property
    def ok(self) -> bool:
        return self.quality != "failed"

    def to_dict(self) -> dict:
        def plain(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "trial": self.trial,
            "quality": self.quality,
            "note": self.note,
            "M": plain(self.M),
            "D": plain(self.D),
            "K": plain(self.K),
            "K_true": plain(self.K_true),
            "K_diag_by_cbsi": self.K_diag_by_cbsi,
        }


def evaluate_trial(
    config: CampaignConfig,
    trial: int,
    excitation: ArrayLike,
    displacements: ArrayLike,
    truth: Structure | None,
    mode: str,
    gain: np.ndarray | None,
) -> TrialResult:
    """Identify one recorded trial and compute its true effective stiffness.

    ``truth`` is the plant's checked ground truth
    (:func:`~sma_nodes.core.dynamics.structure.checked_truth`), or None: a rig without
    one gives a result whose ``K_true`` is None. An identification failure is
    recorded in the result (quality ``failed``), not raised, so one bad trial
    does not lose a campaign.
    """
    K_true = None if truth is None else true_effective_structure(config, truth, mode, gain).K
    try:
        ident = identify(
            excitation,
            displacements,
            config.dt,
            identification_settings(config),
            layout=config.layout,
        )
    except SmaError as exc:
        return TrialResult(trial, "failed", str(exc), None, None, None, K_true)
    m = ident.model
    return TrialResult(
        trial,
        ident.quality,
        ident.era.note,
        m.M,
        m.D,
        m.K,
        K_true,
        K_diag_by_cbsi=stiffness_by_cbsi(ident),
    )


def true_effective_structure(
    config: CampaignConfig, truth: Structure, mode: str, gain: np.ndarray | None
) -> SecondOrderModel:
    """What a perfect identifier finds in the loop of ``truth`` under ``mode`` and ``gain``.

    Today's modes keep :func:`~sma_nodes.core.control.design.effective_structure`; the layout
    loops read the loop the controller runs on the config's layout through its sensors
    (:func:`~sma_nodes.core.control.layout_loops.sensed_structure`).
    """
    if mode in FEEDBACK_MODES:
        return effective_structure(
            closed_loop(sampled_structure(truth, config.dt), gain, mode), truth.B
        )
    return sensed_structure(truth, config.dt, config.layout, mode, gain)


def _identified(matrix: np.ndarray | None) -> np.ndarray:
    """An identified matrix of a trial that is :attr:`TrialResult.ok` (never None there)."""
    if matrix is None:
        raise SmaError("a trial whose quality is not failed has no identified matrices")
    return matrix


def population_summary(results: Iterable[TrialResult]) -> dict:
    """The ``results.json`` entry of a population of :class:`TrialResult`, in trial-index order.

    ``K_diag_true`` is None unless every identified trial has a ground truth
    (see :func:`~sma_nodes.core.statistics.detection.has_truth`); ``K_error_mean`` is the
    mean over the identified trials that have one, None if none has.
    """
    results = by_index(results)
    good = [r for r in results if r.ok]
    truths = [r.K_true for r in good if r.K_true is not None]
    errors = [
        np.linalg.norm(_identified(r.K) - r.K_true) / np.linalg.norm(r.K_true)
        for r in good
        if r.K_true is not None
    ]
    return {
        "K_diag": [np.diag(_identified(r.K)).tolist() for r in good],
        "K_diag_true": (
            [np.diag(K).tolist() for K in truths] if len(truths) == len(good) else None
        ),
        "fallbacks": sum(r.quality == "fallback" for r in results),
        "failed": sum(not r.ok for r in results),
        "K_error_mean": float(np.mean(errors)) if errors else None,
        "K_diag_by_cbsi": {
            name: [
                r.K_diag_by_cbsi[name]
                for r in good
                if r.K_diag_by_cbsi and r.K_diag_by_cbsi[name] is not None
            ]
            for name in CBSI_METHODS
        },
        "trials": [r.to_dict() for r in results],
    }


def _finite_or_none(values):
    return [float(v) if np.isfinite(v) else None for v in np.ravel(values)]


def compare_populations(healthy: dict, present: dict) -> dict:
    """T, p, T_true and p_true of the stiffness diagonal, from two population summaries.

    Without a ground truth for both (:func:`~sma_nodes.core.statistics.detection.has_truth`), T_true and p_true are
    None (``null``) for every element.
    """
    stats = pooled_t(healthy["K_diag"], present["K_diag"])
    if has_truth(healthy, present):
        truth = pooled_t(healthy["K_diag_true"], present["K_diag_true"])
        T_true, p_true = _finite_or_none(truth.T), _finite_or_none(truth.p)
    else:
        T_true = p_true = [None] * len(_finite_or_none(stats.T))
    variants = {}
    for name, rows in healthy.get("K_diag_by_cbsi", {}).items():
        other = present.get("K_diag_by_cbsi", {}).get(name, [])
        if min(len(rows), len(other)) >= 2:
            variant = pooled_t(rows, other)
            variants[name] = {
                "T": _finite_or_none(variant.T),
                "p": _finite_or_none(variant.p),
                "trials": [len(rows), len(other)],
            }
    return {
        "T": _finite_or_none(stats.T),
        "p": _finite_or_none(stats.p),
        "T_true": T_true,
        "p_true": p_true,
        "cbsi_variants": variants,
    }


def by_index(results: Iterable[TrialResult]) -> list[TrialResult]:
    """``results`` in trial-index order (stable: equal indices keep their order)."""
    return sorted(results, key=lambda r: r.trial)


def comparable(healthy: dict, present: dict) -> bool:
    """Whether two population summaries hold the two identified trials each that a t test needs."""
    return min(len(healthy["K_diag"]), len(present["K_diag"])) >= 2


def average_model(results: Iterable[TrialResult]) -> Structure | None:
    """The mean identified M, D, K of the identified trials of ``results``, or None if none was.

    The mean is taken in trial-index order; ``B`` is the identity (collocated actuators).
    """
    good = [r for r in by_index(results) if r.ok]
    if not good:
        return None
    return Structure(
        M=np.mean([_identified(r.M) for r in good], axis=0),
        D=np.mean([_identified(r.D) for r in good], axis=0),
        K=np.mean([_identified(r.K) for r in good], axis=0),
        B=np.eye(_identified(good[0].K).shape[0]),
    )


def design_record(design: GainDesign | LayoutDesign) -> dict:
    """A designed gain as plain lists (stored and reported).

    A :class:`~sma_nodes.core.control.design.GainDesign` (today's modes) gives its gain,
    targets and errors; a :class:`~sma_nodes.core.control.layout_design.LayoutDesign` the gain
    the controller runs, the assigned blocks (DOFs, targets), the spillover, the choice made and
    the feedthrough estimate compensated.
    """
    if isinstance(design, LayoutDesign):
        return {
            "gain": design.controller_gain.tolist(),
            "assigned": {
                name: {"dofs": list(block.dofs), "target": design.targets[name].tolist()}
                for name, block in design.blocks.items()
            },
            "achieved": {name: getattr(design.achieved, name).tolist() for name in ("M", "D", "K")},
            "assignment_error": design.assignment_error(),
            "spillover": design.spillover.lines(),
            "choice": design.choice,
            "feedthrough": None if design.feedthrough is None else design.feedthrough.tolist(),
            "spectral_radius": design.spectral_radius,
        }
    return {
        "gain": design.gain.tolist(),
        "target_K": design.target_K.tolist(),
        "target_D": None if design.target_D is None else design.target_D.tolist(),
        "achieved": {
            "M": design.achieved.M.tolist(),
            "D": design.achieved.D.tolist(),
            "K": design.achieved.K.tolist(),
        },
        "stiffness_error": design.stiffness_error(),
        "spectral_radius": design.spectral_radius,
    }


def design_summary(design: GainDesign | LayoutDesign) -> str:
    """One line on how well a design met its target, and its loop's spectral radius."""
    if isinstance(design, LayoutDesign):
        error = f"assignment error {design.assignment_error():.2e}"
    else:
        error = f"stiffness error {design.stiffness_error():.2e}"
    return f"{error}, spectral radius {design.spectral_radius:.4f}"


def case_entry(
    config: CampaignConfig,
    mode: str,
    gain: np.ndarray | None,
    healthy: Iterable[TrialResult],
    damaged: Iterable[TrialResult],
) -> dict:
    """The ``results.json`` entry of one case from its healthy and damaged :class:`TrialResult` lists."""
    populations = {"healthy": population_summary(healthy), "damaged": population_summary(damaged)}
    noise = noise_levels(config, mode, gain)
    return {
        **populations,
        **compare_populations(populations["healthy"], populations["damaged"]),
        "noise": {"measurement_std": noise[0].tolist(), "process_std": noise[1].tolist()},
        "fed_back_channels": fed_back_channels(config, mode, gain),
    }


def fed_back_channels(config: CampaignConfig, mode: str, gain: ArrayLike | None) -> int:
    """How many of the layout's sensor channels ``mode`` and ``gain`` feed back."""
    if mode in FEEDBACK_MODES:
        return int(feedback_outputs(mode, config.structure.dofs).shape[0])
    law = FeedbackLaw(mode, gain, config.layout.inputs, config.layout.outputs)
    return int(np.count_nonzero(np.any(law.sensor_gain != 0, axis=0)))


#: What a design record tells of its loop beside the achieved matrices (today's designs: the
#: first and the last).
_DESIGN_FACTS = (
    "stiffness_error",
    "assignment_error",
    "assigned",
    "choice",
    "spillover",
    "spectral_radius",
)


def build_document(
    config: CampaignConfig,
    design_trials: Sequence[TrialResult] | None,
    designs: dict,
    cases: dict,
) -> dict:
    """The ``results.json`` document.

    Parameters
    ----------
    config : CampaignConfig
        What ran; the document's ``config`` is its :meth:`~CampaignConfig.to_dict`.
    design_trials : list of TrialResult, or None
        The design population, whose :func:`average_model` is the design
        model; None: no ``design`` entry.
    designs : dict
        ``mode -> design_record(...)`` of every designed gain.
    cases : dict
        ``mode -> entry`` (see :func:`case_entry`).
    """
    document = {"config": config.to_dict()}
    if design_trials is not None:
        model = average_model(design_trials)
        design = (
            {name: getattr(model, name).tolist() for name in ("M", "D", "K")}
            if model is not None
            else {}
        )
        achieved = {
            mode: {**d["achieved"], **{key: d[key] for key in _DESIGN_FACTS if key in d}}
            for mode, d in designs.items()
        }
        document["design"] = {
            **design,
            "population": population_summary(design_trials),
            "gains": {mode: d["gain"] for mode, d in designs.items()},
            "achieved": achieved,
        }
    document["cases"] = cases
    return document
