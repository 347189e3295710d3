"""Per-trial results on disk, so a campaign survives the death of any node.

``<dir>/<label as case_population>/trial_<index>.json`` holds one trial's
announcement and identification, ``invalid_<index>_<trial id>.json`` beside it
why a trial will never be identified, ``<dir>/unannounced/invalid_<trial id>.json``
the same for a trial that sent samples but was never announced;
``<dir>/design_<mode>.json`` one designed gain. Files are written atomically (temp file, then ``os.replace``): a file
that exists is complete.

Every file is a *record*, named by its path relative to the store. The
identifier publishes each record it writes (``on_record``), and a driver on
another host writes the same records into its own store
(:meth:`ResultStore.write_record`), so both hold the same files.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from sma_msgs_py.convert import TrialInfo

from ..core.experiment.results import TrialResult, design_record
from ..core.support.atomic import write_json

__all__ = ["ResultStore"]


def _array(value):
    return None if value is None else np.asarray(value, dtype=float)


class ResultStore:
    """Trial results and designs of one campaign directory.

    ``on_record(name, document)``, if given, is called after each record is written.
    """

    def __init__(self, directory, on_record=None):
        self.directory = Path(directory)
        self._on_record = on_record

    def _save(self, path: Path, document: dict) -> None:
        write_json(path, document)
        if self._on_record is not None:
            self._on_record(path.relative_to(self.directory).as_posix(), document)

    def write_record(self, name: str, document: dict) -> None:
        """Store a record another store wrote (``name`` as it gave it)."""
        path = (self.directory / name).resolve()
        if self.directory.resolve() not in path.parents:
            raise ValueError(f"record {name!r} lies outside {self.directory}")
        if path.is_file() and json.loads(path.read_text()) == document:
            return  # a record published again (a restarted identifier reloads its store): keep the file
        write_json(path, document)

    def records(self):
        """``(name, document)`` of every stored record, in name order."""
        for path in sorted(self.directory.glob("**/*.json")):
            yield path.relative_to(self.directory).as_posix(), json.loads(path.read_text())

    def forget_design(self, mode: str) -> None:
        """Drop a stored design, so that the next one to arrive is known to be new."""
        (self.directory / f"design_{mode}.json").unlink(missing_ok=True)

    def _trial_path(self, label: str, index: int) -> Path:
        return self.directory / label.replace("/", "_") / f"trial_{index:04d}.json"

    @staticmethod
    def _info(info: TrialInfo) -> dict:
        """The announcement as stored: the layout's keys only if the plant declared one (so
        today's record is the one stored before the keys existed)."""
        record = dataclasses.asdict(info)
        for key in ("sensors", "actuators"):
            if not record[key]:
                del record[key]
        return record

    def save_trial(self, info: TrialInfo, result: TrialResult) -> None:
        self._save(
            self._trial_path(info.label, info.index),
            {"info": self._info(info), "result": result.to_dict()},
        )

    def load_trials(self) -> dict:
        """``label -> [(TrialInfo, TrialResult)]`` in index order."""
        populations = {}
        for path in sorted(self.directory.glob("*/trial_*.json")):
            document = json.loads(path.read_text())
            info = TrialInfo(**document["info"])
            r = document["result"]
            result = TrialResult(
                r["trial"],
                r["quality"],
                r["note"],
                _array(r["M"]),
                _array(r["D"]),
                _array(r["K"]),
                _array(r["K_true"]),
                K_diag_by_cbsi=r.get("K_diag_by_cbsi"),
            )
            populations.setdefault(info.label, []).append((info, result))
        return populations

    def done_indices(self, label: str) -> set:
        folder = self.directory / label.replace("/", "_")
        return {int(p.stem.split("_")[1]) for p in folder.glob("trial_*.json")}

    def save_invalid(self, info: TrialInfo, reason: str) -> None:
        """Mark a trial that will never be identified (aborted, or with a gap), for the driver to retry."""
        self._save(
            self.directory
            / info.label.replace("/", "_")
            / f"invalid_{info.index:04d}_{info.trial}.json",
            {"info": self._info(info), "reason": reason},
        )

    def save_unannounced(self, rig: str, trial: int, reason: str) -> None:
        """Mark a trial whose samples came but no announcement at all (no label, no index)."""
        self._save(
            self.directory / "unannounced" / f"invalid_{trial}.json",
            {"rig": rig, "trial": trial, "reason": reason},
        )

    def invalid(self, label: str, index: int, trial: int):
        """The reason a trial of ``label`` was discarded, or None."""
        path = self.directory / label.replace("/", "_") / f"invalid_{index:04d}_{trial}.json"
        return json.loads(path.read_text())["reason"] if path.is_file() else None

    def save_design(self, mode: str, design, trials: int) -> None:
        self._save(
            self.directory / f"design_{mode}.json",
            {"mode": mode, "trials": trials, **design_record(design)},
        )

    def load_design(self, mode: str):
        path = self.directory / f"design_{mode}.json"
        return json.loads(path.read_text()) if path.is_file() else None
