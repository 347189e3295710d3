"""Where and when a benchmark ran, printed around its figures for docs/benchmarks.md.

    from provenance import recorded
    with recorded():
        ...  # the benchmark

prints, before the figures, the date, the commit, the CPU, the BLAS kernels and
the load average, and after them the load average again and the wall time: a
figure means little without the machine and the load it was measured under.
The benchmark's own process runs under the rig's BLAS thread limit, as the
rig's processes do (``limit_blas_threads``); nothing is set for the commands
and nodes it starts.
"""

import contextlib
import datetime
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from sma_nodes.core.support.environment import limit_blas_threads, numerics_environment

__all__ = ["recorded"]

REPO = Path(__file__).resolve().parents[1]


def _commit() -> str:
    def git(*args):
        return subprocess.run(
            ["git", *args], cwd=REPO, capture_output=True, text=True, check=False
        ).stdout.strip()

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    return f"{commit} (uncommitted changes)" if git("status", "--porcelain", "-uno") else commit


def _load() -> str:
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


@contextlib.contextmanager
def recorded(stream=sys.stdout):
    """Print the run's provenance before the benchmark and its load and wall time after it."""
    threads = limit_blas_threads()
    numerics = numerics_environment()
    command = shlex.join([Path(sys.executable).name, *sys.argv])
    print(
        f"# {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, commit {_commit()}, "
        f"{numerics['cpu']} ({os.cpu_count()} cores), {numerics['blas']}, "
        f"load average {_load()} (1, 5, 15 min), {threads}\n# {command}",
        file=stream,
        flush=True,
    )
    start = time.monotonic()
    try:
        yield
    finally:
        print(
            f"# load average at the end {_load()}; wall time {time.monotonic() - start:.1f} s",
            file=stream,
            flush=True,
        )
