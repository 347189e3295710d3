"""Benchmark of ``sma-rig pod``: one setting, three loops, 10 fractions x 10 repeats (prints only).

    .venv/bin/python benchmarks/pod.py [--config FILE] [--jobs N]

1. Baseline: one campaign of the study (three loops, block simulation, as the
   POD runs them) in this process, and what 100 of them would take on
   ``--jobs`` workers at that speed.
2. The whole study (default: ``pod_example.yaml`` with one grid of 0 and 9
   fractions from 0.01 % to 0.6 % for every loop, so every campaign runs all
   three loops) through :func:`sma_nodes.campaign.pod.run_pod` from scratch,
   analysis included.
"""

import argparse  # noqa: E402
import os
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from provenance import recorded  # noqa: E402

from sma_nodes.campaign.pod import run_pod  # noqa: E402
from sma_nodes.campaign.sweep import SweepProgress, run_sweep_campaign  # noqa: E402
from sma_nodes.core.experiment.keys import read_yaml  # noqa: E402
from sma_nodes.core.experiment.offline_campaign import default_jobs  # noqa: E402
from sma_nodes.core.studies.pod import pod_from_dict  # noqa: E402

EXAMPLE = (
    Path(__file__).resolve().parents[1] / "sma_nodes" / "sma_nodes" / "config" / "pod_example.yaml"
)
FRACTIONS = [0.0, *(float(f"{f:.3g}") for f in np.geomspace(1e-4, 6e-3, 9))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(EXAMPLE), help="POD YAML (default: the example)")
    parser.add_argument(
        "--jobs",
        type=int,
        default=default_jobs(),
        help="local worker processes (default: %(default)s)",
    )
    args = parser.parse_args()
    data = read_yaml(args.config)
    data["pod"] = {**data["pod"], "fractions": FRACTIONS, "repeats": 10}
    pod = pod_from_dict(data, source=args.config)
    campaigns = pod.campaigns(pod.grids())
    trial = pod.base.trial
    print(
        f"pod: {len(FRACTIONS)} fractions x 10 repeats = {len(campaigns)} campaigns of "
        f"{trial.samples} samples x {trial.trials} trials, loops {', '.join(pod.cases)}; "
        f"{args.jobs} worker(s), {os.cpu_count()} CPU(s)"
    )
    fraction, repeat, cases = campaigns[-1]
    start = time.monotonic()
    run_sweep_campaign(pod.campaign_config(fraction, repeat, cases).to_dict())
    one = time.monotonic() - start
    print(
        f"baseline: one campaign, block simulation, here {one:6.2f} s   "
        f"(x {len(campaigns)} / {args.jobs} workers = {one * len(campaigns) / args.jobs:.1f} s)"
    )
    with tempfile.TemporaryDirectory() as out:
        start = time.monotonic()
        document = run_pod(pod, out, jobs=args.jobs, progress=SweepProgress(sys.stderr))
        wall = time.monotonic() - start
    print(
        f"pod:      {document['run']['computed']} campaigns and the analysis on {args.jobs} "
        f"worker(s) {wall:7.1f} s   ({wall / len(campaigns):.2f} s per campaign)"
    )
    return 0


if __name__ == "__main__":
    with recorded():
        code = main()
    sys.exit(code)
