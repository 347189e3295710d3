"""Benchmark of ``sma-rig sweep`` on the issue's example sweep (prints, asserts nothing).

    .venv/bin/python benchmarks/sweep.py [--config FILE] [--jobs N] [--out DIR]

1. Baseline: one campaign of the sweep's base point (the same samples,
   trials and cases), run in this process by
   :func:`sma_nodes.core.experiment.offline_campaign.run_campaign` on the per-sample steppers,
   and what the sweep's campaigns would take at that speed on ``--jobs``
   workers (the sweep itself runs them on the block simulation).
2. The whole sweep (default: ``sweep_example.yaml``, 10 points x 8 repeats of
   4,000 samples x 10 trials = 80 campaigns) through :func:`sma_nodes.campaign.sweep.run_sweep`
   on the local process pool, from scratch, against the target of 5 min.
"""

import argparse  # noqa: E402
import os
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from provenance import recorded  # noqa: E402

from sma_nodes.campaign.sweep import SweepProgress, run_sweep  # noqa: E402
from sma_nodes.core.experiment.offline_campaign import default_jobs, run_campaign  # noqa: E402
from sma_nodes.core.studies.sweep import load_sweep  # noqa: E402

EXAMPLE = (
    Path(__file__).resolve().parents[1]
    / "sma_nodes"
    / "sma_nodes"
    / "config"
    / "sweep_example.yaml"
)
TARGET_S = 300.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", default=str(EXAMPLE), help="sweep YAML (default: the example sweep)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=default_jobs(),
        help="local worker processes (default: %(default)s)",
    )
    parser.add_argument(
        "--out", help="sweep directory, must not hold campaigns yet (default: a temporary one)"
    )
    args = parser.parse_args()
    sweep = load_sweep(args.config)
    trial = sweep.base.trial
    print(
        f"sweep: {len(sweep.points)} points x {sweep.settings.repeats} repeats = {sweep.campaigns} "
        "campaigns of "
        f"{trial.samples} samples x {trial.trials} trials, cases "
        f"{', '.join(sweep.base.control.cases)}; "
        f"{args.jobs} worker(s), {os.cpu_count()} CPU(s)"
    )
    start = time.monotonic()
    run_campaign(sweep.campaign_config(sweep.points[0], 0), simulation="stepper")
    one = time.monotonic() - start
    print(
        f"baseline: one campaign, stepper simulation, here {one:7.1f} s   "
        f"(x {sweep.campaigns} / {args.jobs} workers = {one * sweep.campaigns / args.jobs:.1f} s)"
    )
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(args.out or scratch)
        if (out / "campaigns").exists():
            parser.error(f"{out} already holds campaigns; the benchmark runs a sweep from scratch")
        start = time.monotonic()
        document = run_sweep(sweep, out, jobs=args.jobs, progress=SweepProgress(sys.stderr))
        wall = time.monotonic() - start
    print(
        f"sweep:    {document['run']['computed']} campaigns on {args.jobs} worker(s)    "
        f"{wall:8.1f} s   "
        f"({wall / sweep.campaigns:.2f} s per campaign; target <= {TARGET_S:.0f} s: "
        f"{'met' if wall <= TARGET_S else 'NOT met'})"
    )
    return 0


if __name__ == "__main__":
    with recorded():
        code = main()
    sys.exit(code)
