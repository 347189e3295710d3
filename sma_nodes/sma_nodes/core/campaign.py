"""The paper's experiment, offline, over the same steppers the nodes wrap.

1. Healthy open-loop trials are identified and their M, D, K averaged.
2. The SMA gains are designed from that average.
3. Every case runs a healthy and a damaged population; the identified and
   the true effective stiffness of each are compared by the pooled t test.

Every trial has its own random streams, keyed by (population, trial,
stream): the cases of one population share structures, excitation and noise
draws (common random numbers), so their T values differ only through the
loop. Healthy and damaged populations are independent draws.
"""

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from .config import CampaignConfig
from .controller import ControllerStepper, ExcitationGenerator, feedback_outputs
from .design import check_loop, closed_loop, design_gain, effective_structure
from .era import EraSettings
from .cbsi import CBSI_VARIANTS
from .errors import SmaError
from .identify import IdentificationSettings, identify, stiffness_by_cbsi
from .plant import PlantStepper, stationary_rms
from .simulate import run_trial
from .statespace import sampled_structure
from .stats import pooled_t
from .structure import Structure, chain_structure, damage_springs, scatter_springs

__all__ = [
    "POPULATIONS",
    "trial_streams",
    "trial_springs",
    "trial_structure",
    "identification_settings",
    "noise_levels",
    "make_plant",
    "make_controller",
    "TrialResult",
    "campaign_damage",
    "evaluate_trial",
    "run_population_trial",
    "population_summary",
    "compare_populations",
    "run_campaign",
]

#: ``design`` is the healthy open-loop population the gains are designed from.
POPULATIONS = ("design", "healthy", "damaged")
_STREAMS = ("scatter", "measurement", "process", "excitation")


def trial_streams(seed: int, population: str, trial: int) -> dict:
    """The four independent generators of one trial: scatter, measurement, process, excitation."""
    key = POPULATIONS.index(population)
    return {
        name: np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, trial, index)))
        for index, name in enumerate(_STREAMS)
    }


def campaign_damage(config: CampaignConfig, population: str):
    """``(spring, fraction)`` the campaign injects in a population, or None."""
    return (config.damage.spring, config.damage.fraction) if population == "damaged" else None


def trial_springs(config: CampaignConfig, population: str, trial: int, damage=None) -> np.ndarray:
    """The true springs of a trial: nominal, plus scatter, minus ``damage = (spring, fraction)``."""
    s = config.structure
    springs = np.broadcast_to(np.asarray(s.stiffness, float), (s.dofs,))
    if s.scatter == "per_trial" and s.stiffness_std > 0:
        springs = scatter_springs(springs, s.stiffness_std, trial_streams(config.trial.seed, population, trial)["scatter"])
    if damage is not None:
        springs = damage_springs(springs, *damage)
    return np.array(springs)


def trial_structure(config: CampaignConfig, springs) -> Structure:
    s = config.structure
    return chain_structure(s.mass, springs, s.damping_alpha, s.damping_beta, dofs=s.dofs)


def identification_settings(config: CampaignConfig) -> IdentificationSettings:
    i = config.identification
    era = EraSettings(
        rows=i.hankel_rows,
        cols=i.hankel_cols,
        validation_orders=tuple(i.validation_orders),
        method=i.era_method,
        eigenvalue_tolerance=i.eigenvalue_tolerance,
        mac_threshold=i.mac_threshold,
        residue_tolerance=i.residue_tolerance,
    )
    return IdentificationSettings(observer_order=i.observer_order, era=era, cbsi=i.cbsi)


def noise_levels(config: CampaignConfig, mode: str, gain):
    """Absolute noise stds ``(measurement (2N,), process (r,))`` of a case.

    The signal RMS is the analytic stationary one of the nominal healthy
    structure under the excitation: in the case's own loop
    (``loop_signal``) or in open loop (``open_loop_signal``).
    """
    nominal = sampled_structure(trial_structure(config, np.broadcast_to(config.structure.stiffness, (config.structure.dofs,))), config.dt)
    if config.sensors.noise_reference == "open_loop_signal":
        mode, gain = "open_loop", None
    loop = closed_loop(nominal, gain, mode)
    rms = stationary_rms(loop.A, loop.B, nominal.C, config.trial.excitation_std)
    return config.sensors.measurement_noise * rms, np.full(nominal.B.shape[1], config.sensors.process_noise * config.trial.excitation_std)


def make_plant(config: CampaignConfig, population: str, trial: int, measurement_std, process_std, damage=None):
    """The true structure of one trial and its plant stepper, with its own noise streams.

    Returns
    -------
    structure : Structure
    plant : PlantStepper
    """
    streams = trial_streams(config.trial.seed, population, trial)
    structure = trial_structure(config, trial_springs(config, population, trial, damage))
    plant = PlantStepper(sampled_structure(structure, config.dt), measurement_std, process_std, streams["measurement"], streams["process"])
    return structure, plant


def make_controller(config: CampaignConfig, mode: str, gain, population: str, trial: int) -> ControllerStepper:
    """The controller stepper of one trial, with its own excitation stream."""
    streams = trial_streams(config.trial.seed, population, trial)
    dofs = config.structure.dofs
    excitation = ExcitationGenerator(dofs, config.trial.excitation_std, streams["excitation"])
    limit = config.control.force_limit if config.control.force_limit is not None else math.inf
    return ControllerStepper(mode, gain, excitation, dofs, force_limit=limit)


@dataclass(frozen=True)
class TrialResult:
    """Identified and true effective structure of one trial."""

    trial: int
    quality: str
    note: str
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    K_true: np.ndarray
    #: identified K diagonal under each CBSI variant (None: that variant failed)
    K_diag_by_cbsi: dict = None

    @property
    def ok(self) -> bool:
        return self.quality != "failed"

    def to_dict(self) -> dict:
        def plain(a):
            return None if a is None else np.asarray(a).tolist()

        return {"trial": self.trial, "quality": self.quality, "note": self.note, "M": plain(self.M), "D": plain(self.D), "K": plain(self.K), "K_true": plain(self.K_true),
                "K_diag_by_cbsi": self.K_diag_by_cbsi}


def evaluate_trial(config: CampaignConfig, trial: int, excitation, displacements, truth: Structure, mode: str, gain) -> TrialResult:
    """Identify one recorded trial and compute its true effective stiffness.

    An identification failure is recorded in the result (quality ``failed``),
    not raised, so one bad trial does not lose a campaign.
    """
    K_true = effective_structure(sampled_structure(truth, config.dt), gain, mode).K
    try:
        ident = identify(excitation, displacements, config.dt, identification_settings(config))
    except SmaError as exc:
        return TrialResult(trial, "failed", str(exc), None, None, None, K_true)
    m = ident.model
    return TrialResult(trial, ident.quality, ident.era.note, m.M, m.D, m.K, K_true,
                       stiffness_by_cbsi(ident))


def run_population_trial(config: CampaignConfig, mode: str, gain, population: str, trial: int, noise) -> TrialResult:
    """Simulate one trial through the steppers and identify it."""
    truth, plant = make_plant(config, population, trial, *noise, damage=campaign_damage(config, population))
    record = run_trial(plant, make_controller(config, mode, gain, population, trial), config.trial.samples)
    return evaluate_trial(config, trial, record.excitation, record.displacements, truth, mode, gain)


def population_summary(results) -> dict:
    """The ``results.json`` entry of a population of :class:`TrialResult`."""
    good = [r for r in results if r.ok]
    errors = [np.linalg.norm(r.K - r.K_true) / np.linalg.norm(r.K_true) for r in good]
    return {
        "K_diag": [np.diag(r.K).tolist() for r in good],
        "K_diag_true": [np.diag(r.K_true).tolist() for r in good],
        "fallbacks": sum(r.quality == "fallback" for r in results),
        "failed": sum(not r.ok for r in results),
        "K_error_mean": float(np.mean(errors)) if errors else None,
        "K_diag_by_cbsi": {
            name: [r.K_diag_by_cbsi[name] for r in good
                   if r.K_diag_by_cbsi and r.K_diag_by_cbsi[name] is not None]
            for name in CBSI_VARIANTS
        },
        "trials": [r.to_dict() for r in results],
    }


def _finite_or_none(values):
    return [float(v) if np.isfinite(v) else None for v in np.ravel(values)]


def compare_populations(healthy: dict, present: dict) -> dict:
    """T, p, T_true and p_true of the stiffness diagonal, from two population summaries."""
    stats = pooled_t(healthy["K_diag"], present["K_diag"])
    truth = pooled_t(healthy["K_diag_true"], present["K_diag_true"])
    variants = {}
    for name, rows in healthy.get("K_diag_by_cbsi", {}).items():
        other = present.get("K_diag_by_cbsi", {}).get(name, [])
        if min(len(rows), len(other)) >= 2:
            variant = pooled_t(rows, other)
            variants[name] = {"T": _finite_or_none(variant.T), "p": _finite_or_none(variant.p),
                              "trials": [len(rows), len(other)]}
    return {"T": _finite_or_none(stats.T), "p": _finite_or_none(stats.p),
            "T_true": _finite_or_none(truth.T), "p_true": _finite_or_none(truth.p),
            "cbsi_variants": variants}


class _Progress:
    """Calls ``callback(case, population, trial, trials, samples_per_s, eta_s, done, total)``."""

    def __init__(self, callback, total_trials, samples):
        self.callback, self.total, self.samples = callback, total_trials, samples
        self.done, self.start = 0, time.monotonic()

    def tick(self, case, population, index, size):
        self.done += 1
        if self.callback is None:
            return
        elapsed = max(time.monotonic() - self.start, 1e-9)
        rate = self.done * self.samples / elapsed
        eta = (self.total - self.done) * elapsed / self.done
        self.callback(case, population, index, size, rate, eta, self.done, self.total)


def _run_population(pool, config, mode, gain, population, noise, progress, case):
    n = config.trial.trials
    args = [(config, mode, gain, population, trial, noise) for trial in range(n)]
    futures = [pool.submit(run_population_trial, *a) for a in args] if pool else None
    results = []
    for trial in range(n):
        results.append(futures[trial].result() if pool else run_population_trial(*args[trial]))
        progress.tick(case, population, trial + 1, n)
    return results


def run_campaign(config: CampaignConfig, progress=None, jobs: int = 1) -> dict:
    """Run the whole experiment and return the ``results.json`` document.

    Parameters
    ----------
    config : CampaignConfig
    progress : callable, optional
        ``progress(case, population, trial, trials, samples_per_s, eta_s, done, total)``
        after every trial (``done`` of ``total`` trials of the whole campaign).
    jobs : int
        Worker processes for the trials (results do not depend on it).

    Raises
    ------
    DesignError
        If a gain cannot be designed or would destabilise the nominal loop.
    """
    cases = list(config.control.cases)
    n = config.trial.trials
    tracker = _Progress(progress, n * (1 + 2 * len(cases)), config.trial.samples)
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    try:
        open_noise = noise_levels(config, "open_loop", None)
        design_trials = _run_population(pool, config, "open_loop", None, "design", open_noise, tracker, "design")
        good = [r for r in design_trials if r.ok]
        if not good:
            raise SmaError("no design trial could be identified: " + design_trials[0].note)
        dofs = config.structure.dofs
        model = Structure(
            M=np.mean([r.M for r in good], axis=0),
            D=np.mean([r.D for r in good], axis=0),
            K=np.mean([r.K for r in good], axis=0),
            B=np.eye(dofs),
        )
        designs = {
            mode: design_gain(model, config.dt, mode, config.control.target_stiffness_fraction)
            for mode in cases
            if mode != "open_loop"
        }
        document = {
            "config": config.to_dict(),
            "design": {
                "M": model.M.tolist(),
                "D": model.D.tolist(),
                "K": model.K.tolist(),
                "population": population_summary(design_trials),
                "gains": {mode: d.gain.tolist() for mode, d in designs.items()},
                "achieved": {mode: {"M": d.achieved.M.tolist(), "D": d.achieved.D.tolist(), "K": d.achieved.K.tolist(), "stiffness_error": d.stiffness_error(), "spectral_radius": d.spectral_radius} for mode, d in designs.items()},
            },
            "cases": {},
        }
        for mode in cases:
            gain = designs[mode].gain if mode in designs else None
            nominal = sampled_structure(trial_structure(config, np.broadcast_to(config.structure.stiffness, (dofs,))), config.dt)
            check_loop(nominal, gain, mode)
            noise = noise_levels(config, mode, gain)
            populations = {pop: population_summary(_run_population(pool, config, mode, gain, pop, noise, tracker, mode)) for pop in ("healthy", "damaged")}
            document["cases"][mode] = {
                **populations,
                **compare_populations(populations["healthy"], populations["damaged"]),
                "noise": {"measurement_std": noise[0].tolist(), "process_std": noise[1].tolist()},
                "fed_back_channels": int(feedback_outputs(mode, dofs).shape[0]),
            }
        return document
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)


def default_jobs() -> int:
    """Worker processes for a campaign: the available cores, at most 2 per the rig's machine."""
    return max(1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
