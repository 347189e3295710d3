"""Benchmark of the rig's own BLAS thread limit: the commands with and without ``OMP_NUM_THREADS`` (prints only).

    .venv/bin/python benchmarks/thread_limits.py [--pairs N] [--hogs N]

Runs, as a user does, the README's quick-start command
(``sma-rig campaign --config sma_nodes/sma_nodes/config/paper.yaml --out DIR``)
and one POD setting (``pod_example.yaml`` at 5 fixed fractions x 4 repeats, 20
campaigns) as ``sma-rig`` processes, in alternating pairs: once with the
caller's environment stripped of ``OMP_NUM_THREADS`` and
``OPENBLAS_NUM_THREADS`` (what a new user's shell has; the rig sets its own
limit), once with ``OMP_NUM_THREADS=1``. Prints the median wall time and the
median CPU time of each, and their ratio. ``--hogs N`` keeps N busy-looping
processes running beside the commands (a shared machine).
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from provenance import REPO, recorded

from sma_nodes.core.support.environment import THREAD_VARIABLES

SMA_RIG = Path(sys.prefix) / "bin" / "sma-rig"
PAPER = "sma_nodes/sma_nodes/config/paper.yaml"
POD_EXAMPLE = REPO / "sma_nodes" / "sma_nodes" / "config" / "pod_example.yaml"
POD_FRACTIONS = [0.0, 0.001, 0.002, 0.004, 0.008]
POD_REPEATS = 4


def _environments() -> dict:
    """The two callers: a plain shell (no thread variable) and one that sets OMP_NUM_THREADS=1."""
    plain = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    return {"without": plain, "OMP_NUM_THREADS=1": {**plain, "OMP_NUM_THREADS": "1"}}


def _timed(command: list, env: dict) -> tuple:
    """Wall and CPU time (its processes and their children) of one run of ``command``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    subprocess.run(command, env=env, cwd=REPO, check=True, capture_output=True)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _compare(name: str, command_for, pairs: int) -> None:
    times = {label: [] for label in _environments()}
    for pair in range(pairs):
        for label, env in _environments().items():
            with tempfile.TemporaryDirectory() as out:
                times[label].append(_timed(command_for(out), env))
        print(f"  {name} pair {pair + 1}/{pairs} done", file=sys.stderr, flush=True)
    medians = {
        label: tuple(statistics.median(run[i] for run in runs) for i in (0, 1))
        for label, runs in times.items()
    }
    (wall_without, cpu_without), (wall_with, cpu_with) = medians.values()
    for label, (wall, cpu) in medians.items():
        print(f"{name:<11} {label:<18} wall {wall:7.2f} s   CPU {cpu:7.2f} s")
    print(
        f"{name:<11} {'ratio without/with':<18} wall {wall_without / wall_with:7.2f} x   "
        f"CPU {cpu_without / cpu_with:7.2f} x   (median of {pairs} alternating pairs)"
    )


def _pod_config(directory: Path) -> Path:
    data = yaml.safe_load(POD_EXAMPLE.read_text())
    data["pod"] = {**data["pod"], "fractions": POD_FRACTIONS, "repeats": POD_REPEATS}
    path = directory / "pod_setting.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3, help="alternating pairs (default 3)")
    parser.add_argument(
        "--hogs", type=int, default=0, help="busy-looping processes beside the runs (default 0)"
    )
    args = parser.parse_args()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.hogs)]
    try:
        print(f"{args.hogs} busy process(es) beside the commands; {os.cpu_count()} CPU(s)")
        _compare(
            "quick start",
            lambda out: [str(SMA_RIG), "campaign", "--config", PAPER, "--out", out],
            args.pairs,
        )
        with tempfile.TemporaryDirectory() as configs:
            pod = str(_pod_config(Path(configs)))
            print(f"pod: {len(POD_FRACTIONS)} fractions x {POD_REPEATS} repeats, 3 loops")
            _compare(
                "pod",
                lambda out: [str(SMA_RIG), "pod", "--config", pod, "--out", out],
                args.pairs,
            )
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    return 0


if __name__ == "__main__":
    with recorded():
        code = main()
    sys.exit(code)
