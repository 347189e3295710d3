"""Benchmark of the identification chain and the offline campaign (prints, asserts nothing).

    .venv/bin/python benchmarks/identification.py [--repeats N] [--skip-campaign]

0. The simulation of one 10,000-sample trial of the paper's setup in each
   loop: the per-sample steppers against the block path (median wall time,
   and the largest difference relative to each channel's RMS).
1. OKID + robust ERA + CBSI on one 10,000-sample, 3-input open-loop trial of
   the paper's setup, single-threaded: median wall time and stiffness error.
2. On the same data, a baseline from python-control 0.10:
   ``control.markov(Y, U, m)`` + ``control.eigensys_realization`` + the same
   second-order extraction (ZOH-exact continuous modes, then CBSI).
3. The whole offline paper campaign (design, open loop, full-state and
   position feedback) with the default worker count, through the steppers
   and through the block path.
"""

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
from provenance import recorded  # noqa: E402

from sma_nodes.core.control.design import (  # noqa: E402
    closed_loop,
    design_gain,
    effective_structure,
)
from sma_nodes.core.dynamics.block import run_trial_block  # noqa: E402
from sma_nodes.core.dynamics.statespace import DiscreteModel, modal_form  # noqa: E402
from sma_nodes.core.dynamics.steppers import run_steppers  # noqa: E402
from sma_nodes.core.dynamics.structure import chain_structure  # noqa: E402
from sma_nodes.core.experiment.config import CampaignConfig  # noqa: E402
from sma_nodes.core.experiment.offline_campaign import default_jobs, run_campaign  # noqa: E402
from sma_nodes.core.experiment.trial_setup import (  # noqa: E402
    identification_settings,
    make_controller,
    make_plant,
    noise_levels,
)
from sma_nodes.core.identification.cbsi import cbsi  # noqa: E402
from sma_nodes.core.identification.identify import identify  # noqa: E402


def _median_time(function, repeats):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def _baseline(u, y, dt, markov_count, rows, cols):
    """python-control's least-squares Markov parameters and ERA, then our extraction."""
    order = 2 * y.shape[1]
    markov = control.markov(y.T, u.T, markov_count)
    realization, _ = control.eigensys_realization(markov, order, m=rows, n=cols)
    model = DiscreteModel(realization.A, realization.B, realization.C, realization.D, dt)
    return cbsi(modal_form(model))


def _simulations(config, repeats):
    """Stepper vs block on trial 0 of the healthy population, in every loop of the paper."""
    s = config.structure
    nominal = chain_structure(s.mass, s.stiffness, s.damping_alpha, s.damping_beta, dofs=s.dofs)
    for mode in ("open_loop", "full_state", "position"):
        gain = None if mode == "open_loop" else design_gain(nominal, config.dt, mode, 0.05).gain
        noise = noise_levels(config, mode, gain)

        def simulate(runner, mode=mode, gain=gain, noise=noise):
            _, plant = make_plant(config, "healthy", 0, *noise)
            return runner(
                plant, make_controller(config, mode, gain, "healthy", 0), config.trial.samples
            )

        stepper_time, stepper = _median_time(lambda: simulate(run_steppers), max(3, repeats // 5))
        block_time, (block, path) = _median_time(lambda: simulate(run_trial_block), repeats)
        error = max(
            np.max(
                np.abs(getattr(block, name) - getattr(stepper, name))
                / np.sqrt(np.mean(getattr(stepper, name) ** 2, axis=0))
            )
            for name in ("measured", "command", "excitation")
        )
        print(
            f"simulation {mode:10s}: stepper {stepper_time * 1e3:6.1f} ms, block ({path}) {block_time * 1e3:5.2f} ms, "
            f"{stepper_time / block_time:5.1f}x faster; largest |block - stepper| / RMS {error:.1e}"
        )


def _campaign(config, jobs, simulation):
    start = time.perf_counter()
    document = run_campaign(config, jobs=jobs, simulation=simulation)
    elapsed = time.perf_counter() - start
    trials = sum(
        len(c[p]["trials"]) for c in document["cases"].values() for p in ("healthy", "damaged")
    )
    trials += len(document["design"]["population"]["trials"])
    return elapsed, trials, document


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--skip-campaign", action="store_true")
    args = parser.parse_args(argv)

    config = CampaignConfig()
    _simulations(config, args.repeats)
    _, plant = make_plant(config, "healthy", 0, *noise_levels(config, "open_loop", None))
    start = time.perf_counter()
    record = run_steppers(
        plant, make_controller(config, "open_loop", None, "healthy", 0), config.trial.samples
    )
    simulation = time.perf_counter() - start
    K_true = effective_structure(closed_loop(plant.model, None, "open_loop")).K
    u, y, dt = record.excitation, record.displacements, config.dt
    settings = identification_settings(config)

    ours_time, ours = _median_time(lambda: identify(u, y, dt, settings), args.repeats)
    ours_error = np.linalg.norm(ours.model.K - K_true) / np.linalg.norm(K_true)
    print(
        f"trial: {config.trial.samples} samples, {u.shape[1]} inputs, {y.shape[1]} outputs; "
        f"simulation {simulation * 1e3:.1f} ms"
    )
    print(
        f"OKID(p={settings.observer_order}) + robust ERA ({settings.era.rows}x{settings.era.cols}, orders "
        f"{settings.era.validation_orders}) + CBSI: median {ours_time * 1e3:.1f} ms, "
        f"||K_id - K||_F/||K||_F = {ours_error:.2e}, quality {ours.quality}"
    )
    # control.markov assumes C A^k B = 0 beyond its count: with the same Hankel
    # size (121) it truncates the slow open-loop decay; 601 is where it gets
    # within 2x of our accuracy
    for count in (settings.era.rows + settings.era.cols + 1, 601):
        base_time, base = _median_time(
            lambda count=count: _baseline(u, y, dt, count, settings.era.rows, settings.era.cols), 3
        )
        base_error = np.linalg.norm(base.K - K_true) / np.linalg.norm(K_true)
        print(
            f"python-control {control.__version__} markov(m={count}) + eigensys_realization + CBSI: "
            f"median {base_time * 1e3:.1f} ms, ||K_id - K||_F/||K||_F = {base_error:.2e}; "
            f"ours is {base_time / ours_time:.1f}x faster, baseline/ours error {base_error / ours_error:.2f}"
        )

    if not args.skip_campaign:
        jobs = default_jobs()
        times = {}
        for simulation in ("stepper", "block"):
            times[simulation], trials, document = _campaign(config, jobs, simulation)
            print(
                f"offline paper campaign, {simulation} simulation (cases {', '.join(document['cases'])}): "
                f"{times[simulation]:.1f} s for {trials} trials of {config.trial.samples} samples "
                f"with {jobs} worker(s), "
                f"{document['simulation']['stepper_fallbacks']} stepper fallback(s)"
            )
        print(
            f"offline paper campaign: block is {times['stepper'] / times['block']:.1f}x faster than stepper"
        )


if __name__ == "__main__":
    with recorded():
        main()
