"""Book-keeping of announced trials from decoded rig messages, live or from a bag.

The identifier node and ``sma-rig identify`` (offline, on a bag) feed the
same :class:`TrialBook` with the same messages, so a bag re-identified
offline gives the live result. Samples are filed by their sample key; a
sample that arrives before its trial's announcement waits for it.
"""

import time
from dataclasses import dataclass

import numpy as np

from sma_msgs_py import labels
from sma_msgs_py.convert import (
    MessageError,
    TrialInfo,
    joint_count,
    read_force,
    read_matrices,
    read_sensor,
    read_trial,
)

from ..core.dynamics.structure import Structure
from ..core.experiment.results import TrialResult, evaluate_trial
from ..core.identification.assembly import SampleOrderError, TrialAssembler
from ..core.support.errors import SmaError
from .lifecycle import TrialLifecycle

__all__ = ["ReadyTrial", "TrialBook"]


@dataclass
class ReadyTrial:
    """A trial with every sample, its truth and the gain active when it started."""

    info: TrialInfo
    excitation: np.ndarray
    displacements: np.ndarray
    truth: Structure
    mode: str
    gain: np.ndarray

    def evaluate(self, config) -> TrialResult:
        """Identify the trial at its own sample rate and compare it with its truth."""
        return evaluate_trial(
            config.replace(sensors={"rate_hz": self.info.rate_hz}),
            self.info.index,
            self.excitation,
            self.displacements,
            self.truth,
            self.mode,
            self.gain,
        )


class _Open:
    def __init__(self, info, gain):
        self.assembler = TrialAssembler(
            info.samples, {"measured": 2 * info.dofs, "excitation": info.dofs}
        )
        self.gain = gain
        self.completed_at = None


class TrialBook:
    """Assembles the trials of one rig.

    Parameters
    ----------
    rig_id : str
    rejected : callable
        ``rejected(kind, reason)`` for every message that is refused.
    """

    def __init__(self, rig_id: str, rejected):
        self.rig_id = rig_id
        self.rejected = rejected
        self.lifecycle = TrialLifecycle(rig_id)
        self._open = {}
        self._truth = {}
        self.gain = ("open_loop", None)
        self.discarded = []  # (TrialInfo, reason) of trials that will never be identified

    def _discard(self, info, reason):
        self._open.pop(info.trial, None)
        self.lifecycle.close(info.trial)
        self.discarded.append((info, reason))

    def on_trial(self, msg) -> list:
        """A trial announcement; returns the trials that became ready."""
        try:
            info = read_trial(msg)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc))
            return []
        change = self.lifecycle.announce(info)
        if change is None:
            return []
        for other in change.superseded:
            self._discard(
                other, f"superseded by trial {info.trial} before it completed (plant restarted?)"
            )
        if info.state == "aborted":
            if info.trial in self._open:
                self._discard(info, f"aborted by the plant: {info.note}")
            return []
        if change.unannounced:
            # its samples came, its start announcement did not: it cannot be trusted
            self._discard(info, "its start announcement was not received")
            self.rejected(
                "unannounced", f"trial {info.trial} ended but its start was never announced here"
            )
            return []
        if change.started:
            trial = self._open[info.trial] = _Open(info, self.gain)
            for stream, sample in change.early:
                self._add(trial, stream, sample)
        trial = self._open.get(info.trial)
        if trial is None:
            return []
        if info.state == "complete":
            trial.completed_at = time.monotonic()
        return self._ready(info.trial)

    def on_truth(self, msg) -> list:
        try:
            label, m = read_matrices(msg)
            trial = labels.truth_trial(label)
        except (MessageError, ValueError) as exc:
            self.rejected("truth", str(exc))
            return []
        if trial is None:
            return []
        self._truth[trial] = Structure(M=m["M"], D=m["D"], K=m["K"], B=np.eye(m["K"].shape[0]))
        return self._ready(trial)

    def on_gain(self, msg) -> None:
        """The controller's active gain, applied to trials announced from now on."""
        try:
            label, m = read_matrices(msg)
        except MessageError as exc:
            self.rejected("gain", str(exc))
            return
        mode = labels.gain_mode(label)
        self.gain = (mode, None if mode == "open_loop" else m["F"])

    def on_sample(self, stream: str, msg) -> list:
        """A sensor (``measured``) or ``excitation`` sample: a JointState or its CDR bytes."""
        trial_id = labels.trial_of(msg)
        trial = self._open.get(trial_id)
        dofs = self.lifecycle.open[trial_id].dofs if trial is not None else joint_count(msg)
        try:
            sample = read_sensor(msg, dofs) if stream == "measured" else read_force(msg, dofs)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc))
            return []
        if sample.key.rig != self.rig_id:
            self.rejected("foreign", f"sample of rig {sample.key.rig!r}, this is {self.rig_id!r}")
            return []
        if trial is None:
            refused = self.lifecycle.hold(sample.key.trial, stream, sample)
            if refused == "closed":
                self.rejected(
                    "late", f"sample {sample.key.encode()} came after its trial was closed"
                )
            elif refused is not None:
                self.rejected(
                    "unknown_trial", f"sample {sample.key.encode()} belongs to no announced trial"
                )
            return []
        self._add(trial, stream, sample)
        return self._ready(sample.key.trial)

    def _add(self, trial, stream, sample):
        try:
            if not trial.assembler.add(stream, sample.key.index, sample.values, sample.stamp_ns):
                self.rejected("duplicate", f"duplicate {stream} sample {sample.key.encode()}")
        except SampleOrderError as exc:
            self.rejected("out_of_order", f"trial {sample.key.trial}: {exc}")
        except SmaError as exc:
            self.rejected("range", str(exc))

    def _ready(self, trial_id) -> list:
        trial = self._open.get(trial_id)
        info = self.lifecycle.open.get(trial_id)
        if (
            trial is None
            or info.state != "complete"
            or not trial.assembler.complete
            or trial_id not in self._truth
        ):
            return []
        del self._open[trial_id]
        self.lifecycle.close(trial_id)
        mode, gain = trial.gain
        measured = trial.assembler.array("measured")
        return [
            ReadyTrial(
                info,
                trial.assembler.array("excitation"),
                measured[:, : info.dofs],
                self._truth.pop(trial_id),
                mode,
                gain,
            )
        ]

    def expire(self, grace_s: float) -> list:
        """Drop trials announced complete ``grace_s`` ago that still miss samples (a gap).

        Returns ``[(TrialInfo, reason)]``; such a trial is never identified.
        """
        now, expired = time.monotonic(), []
        for trial_id, trial in list(self._open.items()):
            if (
                trial.completed_at is not None
                and now - trial.completed_at > grace_s
                and not trial.assembler.complete
            ):
                missing = {k: v for k, v in trial.assembler.missing().items() if v}
                expired.append((self.lifecycle.open[trial_id], f"gap: samples missing {missing}"))
                self._discard(*expired[-1])
                self.rejected("gap", f"trial {trial_id} completed with samples missing {missing}")
        return expired

    def incomplete(self) -> list:
        """Announced trials still waiting, with their missing sample counts."""
        return [(self.lifecycle.open[i], t.assembler.missing()) for i, t in self._open.items()]
