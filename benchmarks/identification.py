"""Benchmark of the identification chain and the offline campaign (prints, asserts nothing).

    .venv/bin/python benchmarks/identification.py [--repeats N] [--skip-campaign]

1. OKID + robust ERA + CBSI on one 10,000-sample, 3-input open-loop trial of
   the paper's setup, single-threaded: median wall time and stiffness error.
2. On the same data, a baseline from python-control 0.10:
   ``control.markov(Y, U, m)`` + ``control.eigensys_realization`` + the same
   second-order extraction (ZOH-exact continuous modes, then CBSI).
3. The whole offline paper campaign (design, open loop, full-state and
   position feedback) with the default worker count.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy loads BLAS

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from sma_nodes.core.campaign import default_jobs, run_campaign  # noqa: E402
from sma_nodes.core.cbsi import cbsi  # noqa: E402
from sma_nodes.core.config import CampaignConfig  # noqa: E402
from sma_nodes.core.design import effective_structure  # noqa: E402
from sma_nodes.core.identify import identify  # noqa: E402
from sma_nodes.core.simulate import run_trial  # noqa: E402
from sma_nodes.core.statespace import DiscreteModel, modal_form  # noqa: E402
from sma_nodes.core.trial import identification_settings, make_controller, make_plant, noise_levels  # noqa: E402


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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--skip-campaign", action="store_true")
    args = parser.parse_args(argv)

    config = CampaignConfig()
    _, plant = make_plant(config, "healthy", 0, *noise_levels(config, "open_loop", None))
    start = time.perf_counter()
    record = run_trial(plant, make_controller(config, "open_loop", None, "healthy", 0), config.trial.samples)
    simulation = time.perf_counter() - start
    K_true = effective_structure(plant.model, None, "open_loop").K
    u, y, dt = record.excitation, record.displacements, config.dt
    settings = identification_settings(config)

    ours_time, ours = _median_time(lambda: identify(u, y, dt, settings), args.repeats)
    ours_error = np.linalg.norm(ours.model.K - K_true) / np.linalg.norm(K_true)
    print(f"trial: {config.trial.samples} samples, {u.shape[1]} inputs, {y.shape[1]} outputs; simulation {simulation * 1e3:.1f} ms")
    print(f"OKID(p={settings.observer_order}) + robust ERA ({settings.era.rows}x{settings.era.cols}, orders "
          f"{settings.era.validation_orders}) + CBSI: median {ours_time * 1e3:.1f} ms, "
          f"||K_id - K||_F/||K||_F = {ours_error:.2e}, quality {ours.quality}")
    # control.markov assumes C A^k B = 0 beyond its count: with the same Hankel
    # size (121) it truncates the slow open-loop decay; 601 is where it gets
    # within 2x of our accuracy
    for count in (settings.era.rows + settings.era.cols + 1, 601):
        base_time, base = _median_time(lambda: _baseline(u, y, dt, count, settings.era.rows, settings.era.cols), 3)
        base_error = np.linalg.norm(base.K - K_true) / np.linalg.norm(K_true)
        print(f"python-control {control.__version__} markov(m={count}) + eigensys_realization + CBSI: "
              f"median {base_time * 1e3:.1f} ms, ||K_id - K||_F/||K||_F = {base_error:.2e}; "
              f"ours is {base_time / ours_time:.1f}x faster, baseline/ours error {base_error / ours_error:.2f}")

    if not args.skip_campaign:
        jobs = default_jobs()
        start = time.perf_counter()
        document = run_campaign(config, jobs=jobs)
        elapsed = time.perf_counter() - start
        trials = sum(len(c[p]["trials"]) for c in document["cases"].values() for p in ("healthy", "damaged"))
        trials += len(document["design"]["population"]["trials"])
        print(f"offline paper campaign (cases {', '.join(document['cases'])}): {elapsed:.1f} s for {trials} trials "
              f"of {config.trial.samples} samples with {jobs} worker(s)")


if __name__ == "__main__":
    main()
