"""Graph campaign rate with 1, 2 and 3 rigs on this machine (prints, asserts nothing).

    .venv/bin/python benchmarks/multi_rig.py [--rigs 1 2 3] [--trials N] [--samples N]

For each rig count, one recorded graph campaign (``sma-rig campaign --graph --rigs N``'s
driver, each rig's identifier recording its bags): the paper's setup with ``--trials``
trials of ``--samples`` samples per population, all 7 populations. It prints, side by side:

- samples/s over the run and from the first trial's end to the last's;
- each rig node process's CPU share over that span (CPU seconds / wall seconds; 1.00 is one
  core), and the driver's;
- the CPU time per sample of the whole rig graph, and the largest difference of any
  ``K_diag`` from the one-rig run (the results do not depend on the number of rigs).
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

_REPO = Path(__file__).resolve().parents[1]
import numpy as np  # noqa: E402
from provenance import recorded  # noqa: E402
from recording_overhead import cpu_seconds  # noqa: E402  (this script's directory)

from sma_nodes.campaign.driver import GraphCampaign, rig_ids  # noqa: E402
from sma_nodes.core.experiment.config import load_config  # noqa: E402

PAPER = _REPO / "sma_nodes" / "sma_nodes" / "config" / "paper.yaml"


def campaign(rigs: int, workdir: Path, trials: int, samples: int, domain: int) -> dict:
    """One recorded graph campaign on ``rigs`` rigs: its rates, CPU shares and K diagonals."""
    config = load_config(PAPER).replace(trial={"trials": trials, "samples": samples})
    ticks = []  # (monotonic, trials finished, {process: CPU seconds})

    def progress(*args):
        cpu = {name: cpu_seconds(p.pid) for name, p in driver.processes.items()}
        ticks.append((time.monotonic(), args[6], {**cpu, "driver": time.process_time()}))

    driver = GraphCampaign(
        config,
        workdir / f"rigs{rigs}",
        progress=progress,
        domain_id=domain,
        campaign="bench",
        rigs=rig_ids(rigs),
    )
    start = time.monotonic()
    try:
        document = driver.run()
    finally:
        driver.stop()
    (t0, n0, cpu0), (t1, n1, cpu1) = ticks[0], ticks[-1]
    span = t1 - t0
    shares = {name: (cpu1[name] - cpu0[name]) / span for name in cpu1 if name in cpu0}
    nodes = sum(share for name, share in shares.items() if name != "driver")
    return {
        "overall": n1 * samples / (t1 - start),
        "steady": (n1 - n0) * samples / span,
        "shares": shares,
        "cpu_us_per_sample": 1e6 * nodes * span / ((n1 - n0) * samples),
        "K_diag": {
            f"{case}/{population}": np.asarray(entry[population]["K_diag"])
            for case, entry in document["cases"].items()
            for population in ("healthy", "damaged")
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rigs", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()
    print(
        f"graph campaigns, paper setup, {args.trials} trials x {args.samples} samples x 7 "
        f"populations, recorded; {os.cpu_count()} cores; load average before "
        f"{os.getloadavg()[0]:.2f}",
        flush=True,
    )
    runs = {}
    with tempfile.TemporaryDirectory(prefix="sma_multi_rig_") as tmp:
        for index, rigs in enumerate(args.rigs):
            domain = 150 + (os.getpid() + index) % 50
            runs[rigs] = campaign(rigs, Path(tmp), args.trials, args.samples, domain)
            run = runs[rigs]
            differs = max(
                float(np.max(np.abs(run["K_diag"][key] - runs[args.rigs[0]]["K_diag"][key])))
                for key in run["K_diag"]
            )
            shares = ", ".join(f"{name} {share:.2f}" for name, share in run["shares"].items())
            print(
                f"rigs {rigs}: {run['overall']:6.0f} samples/s over the run, {run['steady']:6.0f} "
                f"from the first trial's end to the last's; rig nodes' CPU "
                f"{run['cpu_us_per_sample']:.0f} us per sample; largest |K_diag - {args.rigs[0]} "
                f"rig(s)| {differs:.1e}\n  CPU share per process (1.00 = one core): {shares}",
                flush=True,
            )
    base = runs[args.rigs[0]]["steady"]
    print(
        "steady rate relative to "
        f"{args.rigs[0]} rig(s): "
        + ", ".join(f"{rigs} rigs {run['steady'] / base:.2f}x" for rigs, run in runs.items())
        + f"; load average after {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    with recorded():
        main()
