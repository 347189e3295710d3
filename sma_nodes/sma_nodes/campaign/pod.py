"""``sma-rig pod``: run a POD study's campaigns, resumably, and write its analysis.

The campaigns run on the sweep's runner
(:func:`~sma_nodes.campaign.sweep.run_campaigns`: process pool or Dask,
stored in ``DIR/campaigns/`` as they finish, loaded again on a rerun). Then

* ``DIR/pod.json``: the analysis of :func:`sma_nodes.core.studies.pod.analyse`, the
  config, the grids run and the campaigns that failed;
* ``DIR/hitmiss.csv``: one row per campaign, case and element
  (:data:`~sma_nodes.core.studies.pod.HITMISS_COLUMNS`), so anyone can refit it;
  a layout study's rows start with the campaign's ``layout``.
"""

import csv
from pathlib import Path

import numpy as np

from ..core.statistics.detection import element_name
from ..core.studies.pod import (
    HITMISS_COLUMNS,
    LAYOUT_COLUMN,
    Pod,
    analyse,
    auto_fractions,
    hit_miss_rows,
)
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


def write_hitmiss(path, rows, layouts: bool = False) -> Path:
    """``hitmiss.csv``: the :data:`HITMISS_COLUMNS` of every row (element as ``K11``...),
    after the :data:`LAYOUT_COLUMN` with ``layouts``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    layout_column = [LAYOUT_COLUMN] if layouts else []
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([*layout_column, *HITMISS_COLUMNS])
        for r in rows:
            writer.writerow(
                [
                    *(r[column] for column in layout_column),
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

    A layout study runs every campaign once per layout identified in full, each
    with the seed the campaign has in every layout (paired), and tags its rows
    with the layout.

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
        (the hit/miss rows of :func:`~sma_nodes.core.studies.pod.hit_miss_rows`, with their
        ``layout`` in a layout study), not written.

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
    # (layout or None, the study it belongs to, fraction, repeat, cases) per campaign
    studies = (
        {name: pod.at_layout(name) for name in pod.studied_layouts()}
        if pod.layouts
        else {None: pod}
    )
    campaigns = [
        (name, study, fraction, repeat, cases)
        for name, study in studies.items()
        for fraction, repeat, cases in study.campaigns(grids[name] if pod.layouts else grids)
    ]
    tasks = [
        (
            study.campaign_config(fraction, repeat, cases).to_dict(),
            {"settings": _settings(name, fraction), "repeat": repeat},
        )
        for name, study, fraction, repeat, cases in campaigns
    ]
    records, run = run_campaigns(tasks, store, jobs, scheduler, progress)
    rows, errors = [], []
    for (name, _, fraction, repeat, _), record in zip(campaigns, records):
        if "error" in record:
            where = ", ".join(f"{k} = {v}" for k, v in _settings(name, fraction).items())
            errors.append(f"{where}, repeat {repeat}: {record['error']}")
        else:
            found = hit_miss_rows(record["document"], fraction, repeat, pod.settings.significance)
            rows += found if name is None else [{LAYOUT_COLUMN: name, **r} for r in found]
    document = {
        "config": pod.base.to_dict(),
        "pod": {**pod.to_dict(), "grids": _plain_grids(grids)},
        **analyse(rows, pod, seed=pod.base.trial.seed),
        "campaigns": {"run": len(records), "failed": len(errors), "errors": errors},
    }
    if pod.settings.lengths:
        document["lengths"], more = _length_summary(pod, out, store, jobs, scheduler, progress)
        run = {k: run[k] + more[k] for k in run}
    write_json(out / "pod.json", document)
    write_hitmiss(out / "hitmiss.csv", rows, layouts=bool(pod.layouts))
    return {**document, "run": run, "rows": rows}


def _settings(layout: str | None, fraction: float) -> dict:
    """A campaign's label: its fraction, after its layout in a layout study."""
    return (
        {"damage.fraction": fraction}
        if layout is None
        else {"layout": layout, "damage.fraction": fraction}
    )


def _plain_grids(grids: dict) -> dict:
    """``case -> list`` (or ``layout -> case -> list``) of the grids, for JSON."""
    return {k: _plain_grids(v) if isinstance(v, dict) else list(v) for k, v in grids.items()}
