"""Recording the rig's topics into bags: one bag per population, one file per trial.

A bag directory is ``<record_dir>/<campaign>__<case>_<population>`` (the
population label with ``/`` as ``_``). Each trial is one ``.mcap`` file,
opened when the plant announces the trial and closed once the identifier
has published that trial's result, so a trial's file holds its samples,
announcements, truth, gain and the identification it led to. A SIGKILL
loses only the trial in progress (see :mod:`sma_nodes.bag.writer`).

A trial the plant completed stays open for its own late samples when the next
trial is announced first (one stream can lag behind another: the identifier
takes them on one thread). It is closed once every stream of it is whole, or
once none of its samples came for the grace (:meth:`TrialRecorder.expire`);
until then the next trial's messages wait in memory, in arrival order, and go
into the next file when it opens. Files stay one after another, so a bag's
files are its trials in order.
"""

import threading
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message

from sma_msgs_py import topics
from sma_msgs_py.contract import ACCELERATION
from sma_msgs_py.convert import MessageError, read_trial

from ..bag import BagWriter, TopicInfo
from ..bag.records import LABEL_KEY
from ..core.support.environment import numerics_environment
from .lifecycle import TrialLifecycle

__all__ = ["bag_name", "TrialRecorder"]


def bag_name(campaign: str, label: str) -> str:
    """Directory name of a population's bag."""
    return f"{campaign}__{label.replace('/', '_')}"


class TrialRecorder:
    """Writes every rig message into the file of the trial it belongs to.

    Keyed samples go to their own trial; other messages (clock, gains,
    results) to the newest trial announced. A sample of a trial already
    closed is counted in :attr:`late` and not written. A trial's file is
    ``ok`` only if the plant completed the trial and every sample of it was
    recorded; a file closed with samples missing (none of them came for the
    grace after the next trial began) is ``invalid`` and says how many.
    """

    def __init__(self, directory, campaign: str, rig_id: str, logger):
        self.directory = Path(directory)
        self.campaign = campaign
        self.rig_id = rig_id
        self._logger = logger
        self._writers = {}  # label -> BagWriter
        self._current = None  # (trial id, label)
        self.lifecycle = TrialLifecycle(rig_id)
        self._latched = {}
        self._announced_ns = 0
        self._samples = 0
        self._received = {}  # sample topic -> which indices of the trial in progress were recorded
        self._distinct = {}  # sample topic -> how many
        self._finish_when_commands = False
        # the trial announced while the current one, complete, still waits for its late samples
        self._next = None  # (TrialInfo, latched state at its start, [(stream, message)] in order)
        self._next_finished = False  # the waiting trial's result came: finish it when it starts
        self._last_progress = 0.0  # monotonic time of the current trial's newest sample
        self._lock = threading.Lock()  # the identification worker records its results too
        self.late = 0
        self.recorded = 0
        # the default rig's names in, this rig's names in the bag
        self._names = {name: topics.in_rig(name, rig_id) for name in topics.TOPIC_TYPES}
        self._topics = [
            TopicInfo(self._names[name], topic_type, topics.RECORDED_QOS[name])
            for name, topic_type in topics.TOPIC_TYPES.items()
            if name != topics.ACCELERATIONS
        ]
        # only a bag whose trials have accelerometers holds their topic: today's bags are as before
        self._accelerations = TopicInfo(
            self._names[topics.ACCELERATIONS],
            topics.ACCELERATIONS_TYPE,
            topics.RECORDED_QOS[topics.ACCELERATIONS],
        )

    def _writer(self, label, accelerometers=False):
        if label not in self._writers:
            path = self.directory / bag_name(self.campaign, label)
            custom = {
                "campaign": self.campaign,
                LABEL_KEY: label,
                "rig_id": self.rig_id,
                # where the identified matrices recorded beside the samples were computed
                **{f"numerics_{key}": value for key, value in numerics_environment().items()},
            }
            self._writers[label] = BagWriter(
                path,
                topics=self._topics + ([self._accelerations] if accelerometers else []),
                custom_data=custom,
                append=True,
            )
            self._logger.info(f"recording population {label!r} into {path}")
        return self._writers[label]

    def record(self, topic: str, msg, log_ns: int, key=None) -> None:
        """Record ``msg`` of the default rig's ``topic`` (:data:`sma_msgs_py.topics.SENSORS`, ...)
        received at ``log_ns``; ``key`` is a sample's ``(trial, index)``.

        ``msg`` is a message (serialized here), or the bytes of a raw
        subscription's take, exactly as DDS delivered them.
        """
        taken = isinstance(msg, bytes)
        data = msg if taken else serialize_message(msg)
        with self._lock:
            if topic in topics.LATCHED_TOPICS:
                self._latched[topic] = (data, taken)
            if topic == topics.TRIAL:
                self._announced_ns = log_ns
                self._on_announcement(deserialize_message(msg, DiagnosticArray) if taken else msg)
            message = (topic, data, log_ns, taken, key)
            if self._next is not None and (key is None or key[0] == self._next[0].trial):
                self._next[2].append((topic, message))
                return
            if self._current is None or (key is not None and key[0] != self._current[0]):
                # a sample whose trial's start announcement is still on its way waits for it
                if key is not None and self.lifecycle.hold(key[0], topic, message) == "closed":
                    self.late += 1
                return
            self._write(*message)

    def _write(self, topic, data, log_ns, taken, key):
        self._writers[self._current[1]].write(self._names[topic], data, log_ns, exact_length=taken)
        self.recorded += 1
        if key is not None and 0 <= key[1] < self._samples and topic in self._received:
            self._last_progress = time.monotonic()
            received = self._received[topic]
            if not received[key[1]]:
                received[key[1]] = True
                self._distinct[topic] += 1
                if (
                    self._finish_when_commands and self._distinct[topics.ACTUATOR] == self._samples
                ) or (self._next is not None and not self._missing()):
                    self._end(self._current[0])

    def _missing(self) -> dict:
        """Samples of the current trial not recorded yet, by the rig's topic name."""
        return {
            self._names[topic]: self._samples - n
            for topic, n in self._distinct.items()
            if n < self._samples
        }

    def _on_announcement(self, msg):
        try:
            info = read_trial(msg)
        except MessageError:
            return
        change = self.lifecycle.announce(info)
        if change is None or not change.started:
            return
        if self._next is not None:  # a third trial: the one waiting cannot wait any longer
            self._end(self._current[0])
        latched = {
            topic: (data, taken, self._announced_ns)
            for topic, (data, taken) in self._latched.items()
        }
        if self._current is not None:
            current = self.lifecycle.open.get(self._current[0])
            if current is not None and current.state == "complete" and self._missing():
                self._next = (info, latched, list(change.early))
                self._last_progress = time.monotonic()
                return
            self._end(self._current[0])
        self._start(info, latched, change.early)

    def _start(self, info, latched, early):
        accelerometers = any(kind == ACCELERATION for _, kind in info.channels)
        writer = self._writer(info.label, accelerometers)
        writer.start_trial(
            info.trial,
            label=info.label,
            index=info.index,
            samples=info.samples,
            seed=info.seed,
        )
        self._current = (info.trial, info.label)
        # latched state (the gains) as it stands at the trial's start, so each file is self-contained
        for topic, (data, taken, log_ns) in latched.items():
            writer.write(self._names[topic], data, log_ns, exact_length=taken)
        self._samples, self._finish_when_commands = info.samples, False
        streams = topics.SAMPLE_TOPICS + ((topics.ACCELERATIONS,) if accelerometers else ())
        self._received = {topic: np.zeros(info.samples, dtype=bool) for topic in streams}
        self._distinct = dict.fromkeys(streams, 0)
        for _, message in early:
            self._write(*message)
        if self._next_finished:
            self._next_finished = False
            self._finish_current()

    def _end(self, trial_id, status=None, stopping=False, **info):
        label = self._current[1]
        # a trial it cut off was closed by the one that started: it never completed
        announced = self.lifecycle.open.get(trial_id)
        state = announced.state if announced is not None else "aborted"
        if status is None:
            missing = self._missing()
            status = "aborted" if state != "complete" else "invalid" if missing else "ok"
            if status == "invalid" and stopping:
                # its last samples were still on their way: the recording was cut, not the trial
                status, info["reason"] = (
                    "aborted",
                    f"recorder stopped with samples missing {missing}",
                )
            elif status == "invalid":
                info["reason"] = f"closed with samples missing {missing}"
        self._writers[label].end_trial(status, **info)
        self.lifecycle.close(trial_id)
        self._current = None
        if self._next is not None:
            waiting, self._next = self._next, None
            self._start(*waiting)

    def finish_trial(self, trial_id) -> None:
        """Close the trial's file once its result is recorded and its last command is in."""
        with self._lock:
            if self._next is not None and self._next[0].trial == trial_id:
                # identified while the trial before it still waits for its late samples
                self._next_finished = True
            elif self._current is not None and self._current[0] == trial_id:
                self._finish_current()

    def _finish_current(self) -> None:
        if self._distinct[topics.ACTUATOR] >= self._samples:
            self._end(self._current[0])
        else:
            self._finish_when_commands = True

    def expire(self, grace_s: float) -> None:
        """Close a complete trial that waits for late samples once none came for ``grace_s``
        (wall time), so that the next trial's file opens."""
        with self._lock:
            if self._next is not None and time.monotonic() - self._last_progress > grace_s:
                self._end(self._current[0])

    def discard_trial(self, trial_id, reason: str) -> None:
        """Close the trial's file (the identifier will never identify it): ``aborted`` if the plant
        aborted it, else ``invalid``; with the reason either way."""
        with self._lock:
            if self._current is not None and self._current[0] == trial_id:
                info = self.lifecycle.open.get(trial_id)
                aborted = info is not None and info.state == "aborted"
                self._end(trial_id, "aborted" if aborted else "invalid", reason=reason)

    def close(self) -> None:
        """Close every bag; a trial still open is ended as aborted, or ok if it is whole."""
        with self._lock:
            while self._current is not None:  # the trial waiting for it opens, and is ended too
                self._end(self._current[0], stopping=True)
            for writer in self._writers.values():
                writer.close()
            self._writers.clear()
