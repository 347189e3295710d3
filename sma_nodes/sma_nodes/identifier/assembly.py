"""Book-keeping of announced trials from decoded rig messages, live or from a bag.

The identifier node and ``sma-rig identify`` (offline, on a bag) feed the
same :class:`TrialBook` with the same messages, so a bag re-identified
offline gives the live result. Samples are filed by their sample key; a
sample that arrives before its trial's announcement waits for it.

Ground truth is optional: a trial is identified once the plant has
announced it complete and every sample is in, with the truth that has come
by then (checked by :func:`sma_nodes.core.dynamics.structure.checked_truth`) or
without one. Every message refused and every trial that will not be
identified is reported (``rejected``, :attr:`TrialBook.discarded`), never
dropped silently.
"""

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from sma_msgs_py import labels
from sma_msgs_py.convert import (
    MessageError,
    TrialInfo,
    acceleration_channels,
    joint_channels,
    joint_count,
    merge_channels,
    read_accelerations,
    read_force,
    read_matrices,
    read_sensor,
    read_trial,
)

from ..core.dynamics.layout import Layout
from ..core.dynamics.structure import Structure, checked_truth
from ..core.experiment.results import TrialResult, evaluate_trial
from ..core.identification.assembly import SampleOrderError, TrialAssembler
from ..core.support.errors import SmaError
from .lifecycle import TrialLifecycle

__all__ = ["ReadyTrial", "TrialBook"]

#: The lifecycle stream a ground truth waits on for its trial's announcement.
_TRUTH = "truth"


def _count(streams) -> str:
    """``{stream: count}`` as text: ``12 measured, 12 excitation``."""
    return ", ".join(f"{n} {stream}" for stream, n in streams.items())


@dataclass
class ReadyTrial:
    """A trial with every sample, its checked truth (None: none usable) and the gain active
    when it started."""

    info: TrialInfo
    excitation: np.ndarray
    displacements: np.ndarray  # the layout's identified channels (today's: the displacements)
    truth: Structure | None
    mode: str
    gain: np.ndarray

    def evaluate(self, config) -> TrialResult:
        """Identify the trial at its own sample rate, with the layout its plant declared, and
        compare it with its truth."""
        declared = bool(self.info.sensors or self.info.actuators)
        layout = {
            "sensors": {
                "rate_hz": self.info.rate_hz,
                "channels": [list(c) for c in self.info.channels] if declared else None,
            },
            "actuators": {"dofs": list(self.info.actuator_dofs) if declared else None},
        }
        return evaluate_trial(
            config.replace(**layout),
            self.info.index,
            self.excitation,
            self.displacements,
            self.truth,
            self.mode,
            self.gain,
        )


def _layout(info: TrialInfo) -> Layout:
    return Layout(info.dofs, info.channels, info.actuator_dofs)


class _Open:
    def __init__(self, info, gain):
        channels = info.channels
        widths = {
            "measured": len(joint_channels(channels)),
            "excitation": len(info.actuator_dofs),
        }
        if acceleration_channels(channels):
            widths["accelerations"] = len(acceleration_channels(channels))
        self.assembler = TrialAssembler(info.samples, widths)
        self.gain = gain
        self.truth = None  # {"M", "D", "K"} as the plant sent them, checked when the trial is ready
        self.completed_at = None


class TrialBook:
    """Assembles the trials of one rig.

    Parameters
    ----------
    rig_id : str
    rejected : callable
        ``rejected(kind, reason, trial)`` for every message that is refused
        (``trial``: the trial id it belongs to, None if unknown).
    """

    def __init__(self, rig_id: str, rejected, layout: Layout | None = None):
        self.rig_id = rig_id
        self.rejected = rejected
        # what a sample that comes before its announcement is read with: the layout of this rig's
        # last announcement, or ``layout`` before any (None: today's)
        self._expected = None if layout is None or layout.is_every_mass else layout
        self.lifecycle = TrialLifecycle(rig_id)
        self._open = {}
        self.gain = ("open_loop", None)
        self.discarded = []  # (TrialInfo, reason) of trials that will never be identified
        #: (trial id, reason) of trials that sent samples but no announcement at all
        self.unannounced = []

    def _discard(self, info, reason):
        self._open.pop(info.trial, None)
        self.lifecycle.close(info.trial)
        self.discarded.append((info, reason))

    def on_trial(self, msg) -> list:
        """A trial announcement; returns the trials that became ready."""
        try:
            info = read_trial(msg)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc), None)
            return []
        change = self.lifecycle.announce(info)
        if change is None:
            if info.rig != self.rig_id:
                self.rejected(
                    "foreign",
                    f"trial announcement of rig {info.rig!r}, this is {self.rig_id!r}",
                    None,
                )
            else:
                self.rejected(
                    "late",
                    f"announcement {info.state!r} of trial {info.trial}, which is closed here",
                    info.trial,
                )
            return []
        for trial_id, streams in change.orphaned.items():
            reason = (
                f"its {_count(streams)} came but it was never announced here; dropped when "
                f"trial {info.trial} started"
            )
            self.rejected("unannounced", f"trial {trial_id}: {reason}", trial_id)
            self.unannounced.append((trial_id, reason))
        for other in change.superseded:
            self._discard(
                other, f"superseded by trial {info.trial} before it completed (plant restarted?)"
            )
        if not change.started and info.trial not in self._open:
            # it ended here without its start: its start announcement (and what came before
            # this node heard the plant) was lost, so it cannot be trusted
            reason = "its start announcement was not received" + (
                f" ({_count(change.waited)} came)" if change.waited else " (nor any sample)"
            )
            if info.state == "aborted":
                reason = f"aborted by the plant: {info.note}; {reason}"
            self._discard(info, reason)
            self.rejected(
                "unannounced",
                f"trial {info.trial} ended ({info.state}) but its start was never announced here",
                info.trial,
            )
            return []
        if info.state == "aborted":
            self._discard(info, f"aborted by the plant: {info.note}")
            return []
        if change.started:
            layout = _layout(info)
            self._expected = None if layout.is_every_mass else layout
            trial = self._open[info.trial] = _Open(info, self.gain)
            for stream, item in change.early:
                if stream == _TRUTH:
                    self._take_truth(trial, info.trial, item)
                else:
                    self._add(trial, stream, item)
        trial = self._open[info.trial]
        if info.state == "complete":
            trial.completed_at = time.monotonic()
        return self._ready(info.trial)

    def on_truth(self, msg) -> list:
        """A plant's ground truth of a trial: kept for it until it is ready (or waits for its
        announcement); checked when the trial is identified."""
        try:
            label, m = read_matrices(msg)
            trial_id = labels.truth_trial(label)
        except (MessageError, ValueError) as exc:
            self.rejected("truth", f"ground truth refused: {exc}", None)
            return []
        if trial_id is None:
            self.rejected("truth", f"ground truth refused: label {label!r} is not a truth's", None)
            return []
        if sorted(m) != ["D", "K", "M"]:
            self.rejected(
                "truth",
                f"ground truth of trial {trial_id} refused: it holds {sorted(m)}, not M, D, K",
                trial_id,
            )
            return []
        trial = self._open.get(trial_id)
        if trial is not None:
            self._take_truth(trial, trial_id, m)
            return self._ready(trial_id)
        refused = self.lifecycle.hold(trial_id, _TRUTH, m)
        if refused is not None:
            self.rejected(
                "truth_late",
                f"ground truth of trial {trial_id} came after its trial was closed"
                if refused == "closed"
                else f"ground truth of trial {trial_id}: too many wait for its announcement",
                trial_id,
            )
        return []

    def _take_truth(self, trial, trial_id, matrices):
        if trial.truth is not None:
            self.rejected(
                "truth_duplicate",
                f"a second ground truth of trial {trial_id}: kept the first",
                trial_id,
            )
        else:
            trial.truth = matrices

    def on_gain(self, msg) -> None:
        """The controller's active gain, applied to trials announced from now on."""
        try:
            label, m = read_matrices(msg)
        except MessageError as exc:
            self.rejected("gain", str(exc), None)
            return
        mode = labels.gain_mode(label)
        self.gain = (mode, None if mode == "open_loop" else m["F"])

    def on_sample(self, stream: str, msg) -> list:
        """A sensor (``measured``), ``excitation`` or ``accelerations`` sample: a JointState (a
        JointTrajectory for ``accelerations``) or its CDR bytes."""
        trial_id = labels.trial_of(msg)
        trial = self._open.get(trial_id)
        if trial is not None:
            info = self.lifecycle.open[trial_id]
            dofs, channels, actuators = info.dofs, info.channels, info.actuator_dofs
        elif self._expected is not None:
            layout = self._expected
            dofs, channels, actuators = layout.dofs, layout.channels, layout.actuators
        else:
            dofs, channels, actuators = joint_count(msg), None, None
        try:
            if stream == "accelerations":
                if channels is None:
                    raise MessageError("layout", "accelerations of a trial without accelerometers")
                sample = read_accelerations(msg, dofs, channels)
            elif stream == "measured":
                sample = read_sensor(msg, dofs, channels)
            else:
                sample = read_force(msg, dofs, actuators)
        except MessageError as exc:
            self.rejected(exc.kind, str(exc), trial_id)
            return []
        if sample.key.rig != self.rig_id:
            self.rejected(
                "foreign", f"sample of rig {sample.key.rig!r}, this is {self.rig_id!r}", None
            )
            return []
        if trial is None:
            refused = self.lifecycle.hold(sample.key.trial, stream, sample)
            if refused == "closed":
                self.rejected(
                    "late",
                    f"sample {sample.key.encode()} came after its trial was closed",
                    sample.key.trial,
                )
            elif refused is not None:
                self.rejected(
                    "unknown_trial",
                    f"sample {sample.key.encode()} belongs to no announced trial",
                    sample.key.trial,
                )
            return []
        self._add(trial, stream, sample)
        return self._ready(sample.key.trial)

    def _add(self, trial, stream, sample):
        trial_id = sample.key.trial
        try:
            if not trial.assembler.add(stream, sample.key.index, sample.values, sample.stamp_ns):
                self.rejected(
                    "duplicate", f"duplicate {stream} sample {sample.key.encode()}", trial_id
                )
        except SampleOrderError as exc:
            self.rejected("out_of_order", f"trial {trial_id}: {exc}", trial_id)
        except SmaError as exc:
            self.rejected("range", str(exc), trial_id)

    def _ready(self, trial_id) -> list:
        trial = self._open.get(trial_id)
        info = self.lifecycle.open.get(trial_id)
        if trial is None or info.state != "complete" or not trial.assembler.complete:
            return []
        del self._open[trial_id]
        self.lifecycle.close(trial_id)
        mode, gain = trial.gain
        measured = trial.assembler.array("measured")
        layout = _layout(info)
        if layout.has_acceleration:
            accelerations = trial.assembler.array("accelerations")
            measured = np.array(
                [merge_channels(layout.channels, *row) for row in zip(measured, accelerations)]
            )
        return [
            ReadyTrial(
                info,
                trial.assembler.array("excitation"),
                # today's: the displacements, the very view identified before layouts existed
                measured[:, : info.dofs]
                if layout.is_every_mass
                else measured[:, list(layout.identified_channels)],
                self._checked(trial, info),
                mode,
                gain,
            )
        ]

    def _checked(self, trial, info) -> Structure | None:
        """The trial's truth if one came and it fits the trial; else None (a refused one is reported)."""
        if trial.truth is None:
            return None
        try:
            truth = checked_truth(trial.truth["M"], trial.truth["D"], trial.truth["K"], info.dofs)
        except SmaError as exc:
            self.rejected(
                "truth_invalid",
                f"ground truth of trial {info.trial} rejected, identified without it: {exc}",
                info.trial,
            )
            return None
        # the plant sends M, D, K; its actuators, which a loop's truth depends on, are the layout's
        return dataclasses.replace(truth, B=_layout(info).input_matrix())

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
                self.rejected(
                    "gap", f"trial {trial_id} completed with samples missing {missing}", trial_id
                )
        return expired

    def incomplete(self) -> list:
        """Announced trials still waiting, with their missing sample counts."""
        return [(self.lifecycle.open[i], t.assembler.missing()) for i, t in self._open.items()]
