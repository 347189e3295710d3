"""The paper's experiment, offline, over the same steppers the nodes wrap.

1. Healthy open-loop trials are identified and their M, D, K averaged.
2. The SMA gains are designed from that average.
3. Every case runs a healthy and a damaged population; the identified and
   the true effective stiffness of each are compared by the pooled t test.

The trials are built by :mod:`sma_nodes.core.experiment.trial_setup` (common random numbers:
the cases of one population share their draws, so their T values differ
only through the loop) and summarised by :mod:`sma_nodes.core.experiment.results`.
"""

import dataclasses
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from numpy.typing import ArrayLike

from ..control.design import GainDesign, check_loop, closed_loop, design_gain, verified_loop
from ..control.layout_design import (
    LayoutDesign,
    assignable_block,
    design_layout_gain,
    loop_assigns,
)
from ..control.layout_loops import loop_structure, running_loop, spectral_radius
from ..dynamics.controller import FEEDBACK_MODES, LAYOUT_LOOPS
from ..dynamics.layout import Layout
from ..dynamics.simulate import DEFAULT_SIMULATION, simulate_trial
from ..dynamics.statespace import sampled_structure
from ..dynamics.structure import Structure
from ..support.environment import limit_blas_threads, worker_context
from ..support.errors import ConfigError, SmaError
from .config import CampaignConfig, ControlConfig
from .results import (
    TrialResult,
    average_model,
    build_document,
    case_entry,
    design_record,
    evaluate_trial,
)
from .trial_setup import (
    campaign_damage,
    make_controller,
    make_plant,
    noise_levels,
    nominal_structure,
)

__all__ = [
    "run_population_trial",
    "design_case",
    "design_loop",
    "check_running_loop",
    "check_campaign_layout",
    "layout_record",
    "run_campaign",
    "worker_pool",
    "default_jobs",
]


def run_population_trial(
    config: CampaignConfig,
    mode: str,
    gain: np.ndarray | None,
    population: str,
    trial: int,
    noise: tuple[np.ndarray, np.ndarray],
    simulation: str = DEFAULT_SIMULATION,
) -> TrialResult:
    """Simulate one trial (:func:`~sma_nodes.core.dynamics.simulate.simulate_trial`) and identify it.

    The result's ``simulation`` says which path ran: ``stepper`` is what the
    node graph runs; ``block`` (default) falls back to it when the force limit
    clips.
    """
    truth, plant = make_plant(
        config, population, trial, *noise, damage=campaign_damage(config, population)
    )
    controller = make_controller(config, mode, gain, population, trial)
    record, simulation = simulate_trial(plant, controller, config.trial.samples, simulation)
    outputs = record.measured[:, list(config.layout.identified_channels)]
    result = evaluate_trial(config, trial, record.excitation, outputs, truth, mode, gain)
    return dataclasses.replace(result, simulation=simulation)


def _nominal_model(config: CampaignConfig):
    return sampled_structure(nominal_structure(config), config.dt)


def design_case(
    config: CampaignConfig, design_trials: list, mode: str
) -> GainDesign | LayoutDesign:
    """The ``mode`` gain designed from the design population (its :func:`average_model`).

    The one design step of the offline campaign and the graph driver.

    Parameters
    ----------
    config : CampaignConfig
        The experiment; its ``control`` section and layout shape the design.
    design_trials : list of TrialResult
        The design population, in any order (it is averaged in index order).
    mode : str
        ``full_state`` or ``position`` (today's layout), or a layout loop
        (:data:`~sma_nodes.core.dynamics.controller.LAYOUT_LOOPS`: any layout, designed by
        :func:`~sma_nodes.core.control.layout_design.design_layout_gain` with the config's
        ``control.nearest_target``, and ``control.target_mass_factor`` where every_channel
        feeds back an accelerometer collocated with an actuator; 1 elsewhere).

    Returns
    -------
    GainDesign or LayoutDesign
        Its ``controller_gain`` is what the controller runs.

    Raises
    ------
    SmaError
        If no design trial was identified.
    DesignError
        If the gain cannot be designed or would destabilise the nominal loop.
    """
    model = average_model(design_trials)
    if model is None:
        reason = design_trials[0].note if design_trials else "the design population is empty"
        raise SmaError(f"no design trial could be identified: {reason}")
    design = design_loop(model, config.dt, config.layout, mode, config.control)
    if mode in FEEDBACK_MODES:
        check_loop(closed_loop(_nominal_model(config), design.gain, mode), mode)
    else:
        check_running_loop(config, mode, design.controller_gain)
    return design


def design_loop(
    model: Structure, dt: float, layout: Layout, mode: str, control: ControlConfig
) -> GainDesign | LayoutDesign:
    """The ``mode`` gain of the design ``model``: the one design rule of campaigns and identifiers.

    Today's modes by :func:`~sma_nodes.core.control.design.design_gain`; the layout loops by
    :func:`~sma_nodes.core.control.layout_design.design_layout_gain` on the layout's actuators,
    with ``control.nearest_target``, and ``control.target_mass_factor`` where every_channel
    feeds back an accelerometer collocated with an actuator (1 elsewhere: a study over layouts
    gives all of them one config).

    Raises
    ------
    DesignError
        One line: an unknown mode, or a gain that cannot be designed.
    """
    fraction = control.target_stiffness_fraction
    if mode not in LAYOUT_LOOPS:  # today's modes; design_gain refuses any other name
        return design_gain(model, dt, mode, fraction)
    assigns_mass = mode == "every_channel" and assignable_block(layout, "acceleration").dofs
    return design_layout_gain(
        dataclasses.replace(model, B=layout.input_matrix()),
        dt,
        layout,
        mode,
        fraction,
        mass_factor=control.target_mass_factor if assigns_mass else 1.0,
        nearest=control.nearest_target,
    )


def check_running_loop(config: CampaignConfig, mode: str, gain: ArrayLike | None) -> float:
    """Spectral radius of a layout loop on the nominal structure; refuse one that fails there.

    Raises
    ------
    DesignError
        If the nominal loop is unstable, or has no second-order equivalent with a positive
        definite stiffness.
    """
    loop = running_loop(nominal_structure(config), config.dt, config.layout, mode, gain)
    return verified_loop(
        mode,
        spectral_radius(loop),
        lambda: loop_structure(loop, config.layout.input_matrix())[0].K,
        " on the nominal structure",
    )


def check_campaign_layout(config: CampaignConfig) -> None:
    """Refuse, before any work, a campaign the config's layout cannot run.

    Raises
    ------
    ConfigError
        One line: if the layout does not identify M, D and K in full (the campaign compares
        them); or if ``full_state`` or ``position`` is asked of a layout other than today's
        (they feed back displacement and velocity on every mass: the layout loops run on any
        layout). The same holds offline and through the node graph.
    """
    layout, verdict = config.layout, config.identifiability
    if verdict.level != "full":
        raise ConfigError(
            f"sensors.channels: {verdict.statement()}; a campaign compares M, D and K, so it "
            "needs them in full"
        )
    for case in config.control.cases:
        if case in LAYOUT_LOOPS and not loop_assigns(layout, case):
            raise ConfigError(
                f"control.cases: the {case} loop of this layout assigns nothing: no actuator is "
                "collocated with a sensor it feeds back (see sma-rig layout)"
            )
    if layout.is_every_mass:
        return
    todays = [case for case in config.control.cases if case in ("full_state", "position")]
    if todays:
        raise ConfigError(
            f"control.cases: {todays[0]} feeds back displacement and velocity on every mass; "
            f"on this layout use open_loop, {' or '.join(LAYOUT_LOOPS)}"
        )


def layout_record(config: CampaignConfig) -> dict:
    """The ``results.json`` entry of the layout: its channels, actuators and identifiability."""
    layout, verdict = config.layout, config.identifiability
    return {
        "channels": [list(channel) for channel in layout.channels],
        "actuators": list(layout.actuators),
        "identifiable": verdict.level,
        "statement": verdict.statement(),
    }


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


def _run_population(pool, config, mode, gain, population, noise, progress, case, simulation):
    n = config.trial.trials
    args = [(config, mode, gain, population, trial, noise, simulation) for trial in range(n)]
    futures = [pool.submit(run_population_trial, *a) for a in args] if pool else []
    results = []
    for trial in range(n):
        results.append(futures[trial].result() if pool else run_population_trial(*args[trial]))
        progress.tick(case, population, trial + 1, n)
    return results


def run_campaign(
    config: CampaignConfig,
    progress: Callable | None = None,
    jobs: int = 1,
    simulation: str = DEFAULT_SIMULATION,
) -> dict:
    """Run the whole experiment and return the ``results.json`` document.

    Parameters
    ----------
    config : CampaignConfig
        The experiment: structure, trials, damage, layout, identification and loops.
    progress : callable, optional
        ``progress(case, population, trial, trials, samples_per_s, eta_s, done, total)``
        after every trial (``done`` of ``total`` trials of the whole campaign).
    jobs : int
        Worker processes for the trials (results do not depend on it).
    simulation : str
        ``block`` (default, :data:`~sma_nodes.core.dynamics.simulate.DEFAULT_SIMULATION`) or ``stepper``, as in
        :func:`run_population_trial`. The node graph runs the steppers: its
        results equal a ``stepper`` campaign's to rounding, a ``block`` one's
        to about 1e-11 in K (the identification amplifies the two paths'
        1e-14 rounding differences in the samples).

    Raises
    ------
    ConfigError
        If the layout cannot run the campaign (:func:`check_campaign_layout`).
    DesignError
        If a gain cannot be designed or would destabilise the nominal loop.
    """
    check_campaign_layout(config)
    cases = list(config.control.cases)
    n = config.trial.trials
    tracker = _Progress(progress, n * (1 + 2 * len(cases)), config.trial.samples)
    pool = worker_pool(jobs)
    try:
        open_noise = noise_levels(config, "open_loop", None)
        design_trials = _run_population(
            pool, config, "open_loop", None, "design", open_noise, tracker, "design", simulation
        )
        designs = {
            mode: design_case(config, design_trials, mode) for mode in cases if mode != "open_loop"
        }
        entries = {}
        trial_results = list(design_trials)
        for mode in cases:
            gain = designs[mode].controller_gain if mode in designs else None
            if gain is None:
                nominal = closed_loop(_nominal_model(config), None, mode)
                check_loop(nominal, mode, config.layout.input_matrix())
            noise = noise_levels(config, mode, gain)
            healthy, damaged = (
                _run_population(pool, config, mode, gain, pop, noise, tracker, mode, simulation)
                for pop in ("healthy", "damaged")
            )
            trial_results += healthy + damaged
            entries[mode] = case_entry(config, mode, gain, healthy, damaged)
        document = build_document(
            config, design_trials, {mode: design_record(d) for mode, d in designs.items()}, entries
        )
        fallbacks = (
            sum(r.simulation == "stepper" for r in trial_results) if simulation == "block" else 0
        )
        document["simulation"] = {"method": simulation, "stepper_fallbacks": fallbacks}
        document["layout"] = layout_record(config)
        return document
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)


def worker_pool(jobs: int) -> ProcessPoolExecutor | None:
    """The campaign's ``jobs`` worker processes, started by the fork server
    (:func:`~sma_nodes.core.support.environment.worker_context`), each on one BLAS thread
    (:func:`~sma_nodes.core.support.environment.limit_blas_threads`); None for one job (run in this process)."""
    if jobs <= 1:
        return None
    return ProcessPoolExecutor(jobs, mp_context=worker_context(), initializer=limit_blas_threads)


def default_jobs() -> int:
    """Worker processes for a campaign: the available cores, at most 2 per the rig's machine."""
    return max(
        1,
        min(
            2,
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else os.cpu_count() or 1,
        ),
    )
