"""Book-keeping of announced trials from decoded rig messages, live or from a bag.

The identifier node and ``sma-rig identify`` (offline, on a bag) feed the
same :class:`TrialBook` with the same messages, so a bag re-identified
offline gives the live result. Samples are filed by their sample key; a
sample that arrives before its trial's announcement waits for it.
"""

import time
from dataclasses import dataclass

import numpy as np

from sma_msgs_py.convert import MessageError, TrialInfo, joint_count, read_force, read_matrices, read_sensor, read_trial

from .core.assembly import SampleOrderError, TrialAssembler
from .core.errors import SmaError
from .core.structure import Structure

__all__ = ["ReadyTrial", "TrialBook", "key_of_cdr", "trial_of"]

_EARLY_LIMIT = 1000  # samples kept per trial whose announcement is late


@dataclass
class ReadyTrial:
    """A trial with every sample, its truth and the gain active when it started."""

    info: TrialInfo
    excitation: np.ndarray
    displacements: np.ndarray
    truth: Structure
    mode: str
    gain: np.ndarray


class _Open:
    def __init__(self, info, gain):
        self.info = info
        self.assembler = TrialAssembler(info.samples, {"measured": 2 * info.dofs, "excitation": info.dofs})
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
        self._open = {}
        self._early = {}
        self._truth = {}
        self.gain = ("open_loop", None)
        self.discarded = []  # (TrialInfo, reason) of trials that will never be identified

    def on_trial(self, msg) -> list:
        """A trial announcement; returns the trials that became ready."""
        try:
            info = read_trial(msg)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc))
            return []
        if info.rig != self.rig_id:
            return []
        trial = self._open.get(info.trial)
        if info.state == "aborted":
            self._early.pop(info.trial, None)
            if self._open.pop(info.trial, None) is not None:
                self.discarded.append((info, f"aborted by the plant: {info.note}"))
            return []
        if trial is None:
            if info.state != "running":
                if self._early.pop(info.trial, None) is not None:
                    # its samples came, its start announcement did not: it cannot be trusted
                    self.discarded.append((info, "its start announcement was not received"))
                    self.rejected("unannounced", f"trial {info.trial} ended but its start was never announced here")
                return []
            # a plant runs one trial at a time: one still running was cut off (a restarted plant)
            for other_id, other in list(self._open.items()):
                if other.info.state == "running":
                    del self._open[other_id]
                    self.discarded.append((other.info, f"superseded by trial {info.trial} before it completed (plant restarted?)"))
            trial = self._open[info.trial] = _Open(info, self.gain)
            for stream, sample in self._early.pop(info.trial, []):
                self._add(trial, stream, sample)
        trial.info = info
        if info.state == "complete":
            trial.completed_at = time.monotonic()
        return self._ready(info.trial)

    def on_truth(self, msg) -> list:
        try:
            label, m = read_matrices(msg)
            trial = int(label.rsplit("/", 1)[1]) if label.startswith("emulator_truth/trial/") else None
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
        mode = label.split("/", 1)[-1]
        self.gain = (mode, None if mode == "open_loop" else m["F"])

    def on_sample(self, stream: str, msg) -> list:
        """A sensor (``measured``) or ``excitation`` sample: a JointState or its CDR bytes."""
        trial_id = trial_of(msg)
        trial = self._open.get(trial_id)
        dofs = trial.info.dofs if trial is not None else joint_count(msg)
        try:
            sample = read_sensor(msg, dofs) if stream == "measured" else read_force(msg, dofs)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc))
            return []
        if sample.key.rig != self.rig_id:
            self.rejected("foreign", f"sample of rig {sample.key.rig!r}, this is {self.rig_id!r}")
            return []
        if trial is None:
            early = self._early.setdefault(sample.key.trial, [])
            if len(early) < _EARLY_LIMIT:
                early.append((stream, sample))
            else:
                self.rejected("unknown_trial", f"sample {sample.key.encode()} belongs to no announced trial")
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
        if trial is None or trial.info.state != "complete" or not trial.assembler.complete or trial_id not in self._truth:
            return []
        del self._open[trial_id]
        mode, gain = trial.gain
        measured = trial.assembler.array("measured")
        return [ReadyTrial(trial.info, trial.assembler.array("excitation"), measured[:, : trial.info.dofs], self._truth.pop(trial_id), mode, gain)]

    def expire(self, grace_s: float) -> list:
        """Drop trials announced complete ``grace_s`` ago that still miss samples (a gap).

        Returns ``[(TrialInfo, reason)]``; such a trial is never identified.
        """
        now, expired = time.monotonic(), []
        for trial_id, trial in list(self._open.items()):
            if trial.completed_at is not None and now - trial.completed_at > grace_s and not trial.assembler.complete:
                missing = {k: v for k, v in trial.assembler.missing().items() if v}
                del self._open[trial_id]
                expired.append((trial.info, f"gap: samples missing {missing}"))
                self.rejected("gap", f"trial {trial_id} completed with samples missing {missing}")
        self.discarded.extend(expired)
        return expired

    def incomplete(self) -> list:
        """Announced trials still waiting, with their missing sample counts."""
        return [(t.info, t.assembler.missing()) for t in self._open.values()]


def key_of_cdr(data: bytes):
    """``(trial, index)`` of the sample key in a serialized (CDR) stamped message's frame_id, or None.

    A ``std_msgs/Header`` leads the message: encapsulation (4 bytes), stamp
    (8), then frame_id as a length-prefixed string; read without decoding the rest.
    """
    try:
        order = "little" if data[1] == 1 else "big"
        length = int.from_bytes(data[12:16], order)
        _, trial, index = bytes(data[16 : 16 + length - 1]).decode("ascii").rsplit("/", 2)
        return int(trial), int(index)
    except (IndexError, ValueError, UnicodeDecodeError):
        return None


def trial_of(msg):
    """The trial id in a sample message's (or its CDR bytes') key, or None (not a sample, or a malformed key)."""
    if isinstance(msg, bytes):
        key = key_of_cdr(msg)
        return None if key is None else key[0]
    if not hasattr(msg, "header"):
        return None
    try:
        return int(msg.header.frame_id.rsplit("/", 2)[1])
    except (ValueError, IndexError):
        return None
