"""``sma-rig sweep``: run every campaign of a sweep, resumably, on a process pool or Dask.

Each campaign is one call of :func:`sma_nodes.core.experiment.offline_campaign.run_campaign`,
the offline campaign entry point, so a faster offline path speeds sweeps up
too. A finished campaign is written at once to
``DIR/campaigns/<key>.json``, ``key`` a hash of its whole configuration; a
rerun of the same command loads those files instead of running them again.
``sweep.json`` is always built from the stored files in grid order, so it
does not depend on the engine, the worker count or the order of completion.
"""

import hashlib
import json
import signal
import sys
import time
from pathlib import Path

from ..core.experiment.config import config_from_dict
from ..core.experiment.offline_campaign import run_campaign
from ..core.studies.sweep import Sweep, campaign_detections, point_summary
from ..core.support.atomic import write_json
from ..core.support.environment import limit_blas_threads, worker_context
from ..core.support.errors import SmaError, prefixed

__all__ = [
    "campaign_key",
    "CampaignStore",
    "run_sweep_campaign",
    "run_campaigns",
    "run_sweep",
    "SweepProgress",
]


def campaign_key(config_dict: dict) -> str:
    """Name of a campaign's file: a hash of its configuration (seed included)."""
    return hashlib.sha256(json.dumps(config_dict, sort_keys=True).encode()).hexdigest()[:24]


class CampaignStore:
    """The finished campaigns of a sweep directory, one JSON file each."""

    def __init__(self, directory):
        self.directory = Path(directory)

    def path(self, key: str) -> Path:
        return self.directory / f"{key}.json"

    def load(self, key: str):
        """The stored record of a campaign, or None if it has not finished."""
        path = self.path(key)
        return json.loads(path.read_text()) if path.is_file() else None

    def save(self, key: str, record: dict) -> None:
        write_json(self.path(key), record)  # atomic: a file that exists is complete


def run_sweep_campaign(config_dict: dict) -> dict:
    """One whole campaign: ``{"document": results.json}`` or ``{"error": reason}``.

    A campaign that cannot be run (a gain that cannot be designed, no
    identifiable design trial) is recorded as failed, not raised, so it does
    not stop the sweep and is not retried on resume. It runs on one BLAS thread
    (:func:`~sma_nodes.core.support.environment.limit_blas_threads`) in whichever process runs it:
    a local pool's or a Dask worker.
    """
    limit_blas_threads()
    try:
        return {"document": run_campaign(config_from_dict(config_dict))}
    except SmaError as exc:
        return {"error": str(exc)}


def _ignore_interrupts():
    signal.signal(
        signal.SIGINT, signal.SIG_IGN
    )  # the parent handles Ctrl-C and terminates the pool


def _indexed(task):
    index, config_dict = task
    return index, run_sweep_campaign(config_dict)


def _local(tasks, jobs: int):
    """``(index, record)`` of every task as it finishes, on ``jobs`` processes."""
    if jobs <= 1:
        for task in tasks:
            yield _indexed(task)
        return
    pool = worker_context().Pool(min(jobs, len(tasks)), initializer=_ignore_interrupts)
    try:
        yield from pool.imap_unordered(_indexed, tasks, chunksize=1)
        pool.close()
    finally:
        pool.terminate()
        pool.join()


def _dask(tasks, address: str):
    """``(index, record)`` of every task as it finishes, on the Dask cluster at ``address``."""
    from distributed import Client, as_completed

    unreachable = (OSError, ValueError)  # unreachable, or not an address
    with prefixed(f"cannot reach the Dask scheduler at {address}: ", unreachable, SmaError):
        client = Client(address, timeout="10s")
    futures = {
        client.submit(run_sweep_campaign, config_dict, pure=False): index
        for index, config_dict in tasks
    }
    try:
        for future in as_completed(futures):
            yield futures[future], future.result()
    finally:
        client.cancel(list(futures))
        client.close()


class SweepProgress:
    """A progress line on ``stream``: campaigns done/total, the current point, the ETA."""

    def __init__(self, stream=sys.stderr, width: int = 24):
        self.stream, self.width = stream, width
        self.interactive = stream.isatty()
        self.start = self.last = self.tick = time.monotonic()
        self.computed = 0

    def __call__(
        self, done: int, total: int, computed: int, remaining: int, settings: dict, repeat: int
    ) -> None:
        now = time.monotonic()
        if computed <= self.computed:  # a new run (a POD's pilot, its lengths): time it alone
            self.start = self.tick
        self.computed, self.tick = computed, now
        elapsed = now - self.start
        eta = remaining * elapsed / computed if computed else float("nan")
        eta_text = f"{eta // 60:.0f} min {eta % 60:02.0f} s" if eta == eta else "--"
        filled = round(self.width * done / total) if total else self.width
        point = ", ".join(f"{k}={v}" for k, v in settings.items())
        bar = "=" * filled + " " * (self.width - filled)
        text = f"[{bar}] {done}/{total} campaigns | {point} r{repeat} | ETA {eta_text}"
        if self.interactive:
            self.stream.write("\r\033[K" + text + ("\n" if done == total else ""))
        elif done == total or time.monotonic() - self.last > 5:
            self.stream.write(text + "\n")
            self.last = time.monotonic()
        self.stream.flush()


def run_campaigns(tasks, directory, jobs: int = 1, scheduler: str = None, progress=None):
    """Run (or load) whole campaigns, each stored in ``directory`` as it finishes.

    The one runner of sweeps and POD studies.

    Parameters
    ----------
    tasks : list of (dict, dict)
        ``(config dict, label)`` per campaign; the label (``settings`` and
        ``repeat``) is stored in the campaign's record and shown by ``progress``.
    directory : path
        The :class:`CampaignStore` directory.
    jobs : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a Dask distributed scheduler to run the campaigns on.
    progress : callable, optional
        ``progress(done, total, computed, remaining, settings, repeat)`` after each campaign;
        ``computed`` counts the campaigns run (not loaded) in this call.

    Returns
    -------
    records : list of dict
        ``{**label, "document": ...}`` or ``{**label, "error": ...}`` per task, in task order.
    run : dict
        ``{"computed", "loaded"}``.
    """
    store = CampaignStore(directory)
    keys = [campaign_key(config_dict) for config_dict, _ in tasks]
    records = {index: store.load(key) for index, key in enumerate(keys)}
    pending = [(index, tasks[index][0]) for index, record in records.items() if record is None]
    loaded = len(tasks) - len(pending)
    engine = (
        () if not pending else _dask(pending, scheduler) if scheduler else _local(pending, jobs)
    )
    for computed, (index, record) in enumerate(engine, start=1):
        label = tasks[index][1]
        records[index] = {**label, **record}
        store.save(keys[index], records[index])
        if progress:
            progress(
                loaded + computed,
                len(tasks),
                computed,
                len(pending) - computed,
                label["settings"],
                label["repeat"],
            )
    return [records[index] for index in range(len(tasks))], {
        "computed": len(pending),
        "loaded": loaded,
    }


def run_sweep(sweep: Sweep, out, jobs: int = 1, scheduler: str = None, progress=None) -> dict:
    """Run (or resume) every campaign of ``sweep`` into ``out`` and write ``out/sweep.json``.

    Parameters
    ----------
    sweep : Sweep
    out : path
        The sweep directory; finished campaigns go to ``out/campaigns/``.
    jobs, scheduler, progress
        As in :func:`run_campaigns`.

    Returns
    -------
    dict
        The ``sweep.json`` document, plus ``"run": {"computed", "loaded"}`` (not written).
    """
    out = Path(out)
    repeats = sweep.settings.repeats
    tasks = [
        (
            sweep.campaign_config(settings, repeat).to_dict(),
            {"settings": settings, "repeat": repeat},
        )
        for settings in sweep.points
        for repeat in range(repeats)
    ]
    records, run = run_campaigns(tasks, out / "campaigns", jobs, scheduler, progress)
    significance = sweep.settings.significance
    points = []
    for start in range(0, len(tasks), repeats):
        outcomes = [
            r["error"] if "error" in r else campaign_detections(r["document"], significance)
            for r in records[start : start + repeats]
        ]
        points.append(point_summary(tasks[start][1]["settings"], outcomes, significance))
    document = {"config": sweep.base.to_dict(), "sweep": sweep.to_dict(), "points": points}
    write_json(out / "sweep.json", document)
    return {**document, "run": run}
