"""``sma-rig pod``: run a POD study's campaigns, resumably, and write its analysis.

The campaigns run on the sweep's runner
(:func:`~sma_nodes.campaign.sweep.run_campaigns`: process pool or Dask,
stored in ``DIR/campaigns/`` as they finish, loaded again on a rerun). Then

* ``DIR/pod.json``: the analysis of :func:`sma_nodes.core.studies.pod.analyse`, the
  config, the grids run and the campaigns that failed;
* ``DIR/hitmiss.csv``: one row per campaign, case and element
  (:data:`~sma_nodes.core.studies.pod.HITMISS_COLUMNS`), so anyone can refit it.
"""

import csv
from pathlib import Path

import numpy as np

from ..core.statistics.detection import element_name
from ..core.studies.pod import HITMISS_COLUMNS, Pod, analyse, auto_fractions, hit_miss_rows
from ..core.support.atomic import write_json
from .sweep import run_campaigns

__all__ = ["run_pod", "write_hitmiss"]


def _pilot_grids(pod: Pod, store: Path, jobs, scheduler, progress) -> dict:
    """``fractions: auto``: pilot campaigns at ``damage.fraction``, then a grid per case."""
    fraction = pod.base.damage.fraction
    tasks = [
        (pod.pilot_config(r).to_dict(), {"settings": {"pilot": fraction}, "repeat": r})
        for r in range(pod.settings.pilot_repeats)
    ]
    records, _ = run_campaigns(tasks, store, jobs, scheduler, progress)
    element = pod.base.damage.spring - 1
    grids = {}
    for case in pod.cases:
        rows = [
            row
            for record in records
            if "document" in record
            for row in hit_miss_rows(record["document"], fraction, 0, pod.settings.significance)
            if row["case"] == case and row["element"] == element
        ]
        T = float(np.mean([r["T"] for r in rows])) if rows else float("nan")
        dof = sum(rows[0]["trials"]) - 2 if rows else 2 * pod.base.trial.trials - 2
        grids[case] = auto_fractions(T, fraction, dof, pod.settings.significance)
    return grids


def write_hitmiss(path, rows) -> Path:
    """``hitmiss.csv``: the :data:`HITMISS_COLUMNS` of every row (element as ``K11``...)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(HITMISS_COLUMNS)
        for r in rows:
            writer.writerow(
                [
                    r["case"],
                    element_name(r["element"]),
                    repr(r["fraction"]),
                    r["repeat"],
                    r["seed"],
                    int(r["hit"]),
                    repr(r["T"]),
                    "" if r["p"] is None else repr(r["p"]),
                ]
            )
    return path


def _length_summary(pod: Pod, out: Path, store: Path, jobs, scheduler, progress) -> dict:
    """The study again at each ``pod.lengths`` value, in ``out/lengths/<key>-<value>/``.

    Returns ``{"key", "values", "element", "cases": {case: {"a90", "a90_95", "why"}}}``
    on the damaged spring's own element, one entry per value, and the ``run``
    counts of those studies.
    """
    run = {"computed": 0, "loaded": 0}
    ((dotted, values),) = pod.settings.lengths.items()
    name = element_name(pod.base.damage.spring - 1)
    cases = {}
    for value in values:
        sub = run_pod(
            pod.at_length(value),
            out / "lengths" / f"{dotted.split('.')[1]}-{value}",
            jobs,
            scheduler,
            progress,
            store=store,
        )
        run = {k: run[k] + sub["run"][k] for k in run}
        for case, fits in sub["cases"].items():
            entry = cases.setdefault(case, {"a90": [], "a90_95": [], "why": []})
            fit = fits[name]
            entry["a90"].append(fit["a90"])
            entry["a90_95"].append(fit["a90_95"] if fit["exists"] else None)
            entry["why"].append(fit["why"])
    return {"key": dotted, "values": list(values), "element": name, "cases": cases}, run


def run_pod(pod: Pod, out, jobs: int = 1, scheduler: str = None, progress=None, store=None) -> dict:
    """Run (or resume) a POD study into ``out``; write ``pod.json`` and ``hitmiss.csv``.

    Parameters
    ----------
    pod : Pod
    out : path
    jobs, scheduler, progress
        As in :func:`~sma_nodes.campaign.sweep.run_campaigns`.
    store : path, optional
        The campaign store (default ``out/campaigns``); the length-of-test
        studies share their parent's.

    Returns
    -------
    dict
        The ``pod.json`` document, plus ``"run": {"computed", "loaded"}`` and ``"rows"``
        (the hit/miss rows of :func:`~sma_nodes.core.studies.pod.hit_miss_rows`), not written.

    Raises
    ------
    SmaError
        If ``fractions: auto`` cannot place a grid from the pilot.
    """
    out = Path(out)
    store = out / "campaigns" if store is None else Path(store)
    grids = (
        _pilot_grids(pod, store, jobs, scheduler, progress)
        if pod.settings.fractions == "auto"
        else pod.grids()
    )
    campaigns = pod.campaigns(grids)
    tasks = [
        (
            pod.campaign_config(fraction, repeat, cases).to_dict(),
            {"settings": {"damage.fraction": fraction}, "repeat": repeat},
        )
        for fraction, repeat, cases in campaigns
    ]
    records, run = run_campaigns(tasks, store, jobs, scheduler, progress)
    rows, errors = [], []
    for (fraction, repeat, _), record in zip(campaigns, records):
        if "error" in record:
            errors.append(f"damage.fraction = {fraction}, repeat {repeat}: {record['error']}")
        else:
            rows += hit_miss_rows(record["document"], fraction, repeat, pod.settings.significance)
    document = {
        "config": pod.base.to_dict(),
        "pod": {**pod.to_dict(), "grids": {case: list(grid) for case, grid in grids.items()}},
        **analyse(rows, pod, seed=pod.base.trial.seed),
        "campaigns": {"run": len(records), "failed": len(errors), "errors": errors},
    }
    if pod.settings.lengths:
        document["lengths"], more = _length_summary(pod, out, store, jobs, scheduler, progress)
        run = {k: run[k] + more[k] for k in run}
    write_json(out / "pod.json", document)
    write_hitmiss(out / "hitmiss.csv", rows)
    return {**document, "run": run, "rows": rows}
