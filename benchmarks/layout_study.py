"""Benchmark of the layout study: ``sma-rig pod`` over layouts, against one campaign (prints only).

    .venv/bin/python benchmarks/layout_study.py [--config FILE] [--jobs N] [--out DIR]

1. Baseline: one campaign of the study in this process, the heaviest (fraction 0, where every
   loop of the layout runs) of its first layout, and what all the study's campaigns would take
   on ``--jobs`` workers at that speed.
2. The whole study (default: ``docs/pod/layout_study.yaml``, its own grids) through
   :func:`sma_nodes.campaign.pod.run_pod` from scratch, analysis included, into ``--out`` (a
   temporary directory by default): its ``report/report.md`` is the study's report.

The target of issue 28: 5 layouts x 2 loops within 10 minutes on 2 workers.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from provenance import recorded

from sma_nodes.campaign.pod import run_pod
from sma_nodes.campaign.sweep import SweepProgress, run_sweep_campaign
from sma_nodes.core.experiment.offline_campaign import default_jobs
from sma_nodes.core.studies.pod import load_pod

STUDY = Path(__file__).resolve().parents[1] / "docs" / "pod" / "layout_study.yaml"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(STUDY), help="layout study (default: %(default)s)")
    parser.add_argument("--jobs", type=int, default=default_jobs(), help="worker processes")
    parser.add_argument("--out", help="keep the study here (default: a temporary directory)")
    args = parser.parse_args()
    pod = load_pod(args.config)
    layouts = pod.studied_layouts()
    count = sum(len(pod.at_layout(name).campaigns(pod.at_layout(name).grids())) for name in layouts)
    trial = pod.base.trial
    print(
        f"layout study: {len(layouts)} layouts, loops {', '.join(pod.cases)}, {count} campaigns of "
        f"{trial.samples} samples x {trial.trials} trials; {args.jobs} worker(s), "
        f"{os.cpu_count()} CPU(s)"
    )
    first = pod.at_layout(layouts[0])
    fraction, repeat, cases = first.campaigns(first.grids())[0]
    start = time.monotonic()
    run_sweep_campaign(first.campaign_config(fraction, repeat, cases).to_dict())
    one = time.monotonic() - start
    print(
        f"baseline: one campaign ({layouts[0]}, {', '.join(cases)}) here {one:6.2f} s   "
        f"(x {count} / {args.jobs} workers = {one * count / args.jobs:.1f} s)"
    )
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or scratch
        start = time.monotonic()
        document = run_pod(pod, out, jobs=args.jobs, progress=SweepProgress(sys.stderr))
        wall = time.monotonic() - start
    print(
        f"study:    {document['run']['computed']} campaigns and the analysis on {args.jobs} "
        f"worker(s) {wall:7.1f} s   ({wall / max(count, 1):.2f} s per campaign; target 600 s)"
    )
    return 0


if __name__ == "__main__":
    with recorded():
        code = main()
    sys.exit(code)
