"""Recording the rig's topics into bags: one bag per population, one file per trial.

A bag directory is ``<record_dir>/<campaign>__<case>_<population>`` (the
population label with ``/`` as ``_``). Each trial is one ``.mcap`` file,
opened when the plant announces the trial and closed once the identifier
has published that trial's result, so a trial's file holds its samples,
announcements, truth, gain and the identification it led to. A SIGKILL
loses only the trial in progress (see :mod:`sma_nodes.bag.writer`).
"""

import threading
from pathlib import Path

from rclpy.serialization import serialize_message

from sma_msgs_py import topics
from sma_msgs_py.convert import MessageError, read_trial

from .bag import BagWriter, TopicInfo

__all__ = ["RECORDED_QOS", "bag_name", "TrialRecorder"]

#: The QoS each rig topic is offered with, as recorded in the bag.
RECORDED_QOS = {
    topics.SENSORS: topics.STREAM_QOS,
    topics.EXCITATION: topics.STREAM_QOS,
    topics.ACTUATOR: topics.STREAM_QOS,
    topics.TRIAL: topics.EVENT_QOS,
    topics.TRUTH: topics.EVENT_QOS,
    topics.ACTIVE_GAIN: topics.LATCHED_QOS,
    topics.DESIGNED_GAIN: topics.LATCHED_QOS,
    topics.IDENTIFIED: topics.REPORT_QOS,
    topics.DAMAGE_REPORT: topics.REPORT_QOS,
    topics.CLOCK: topics.CLOCK_QOS,
}


_LATCHED = (topics.ACTIVE_GAIN, topics.DESIGNED_GAIN)


def bag_name(campaign: str, label: str) -> str:
    """Directory name of a population's bag."""
    return f"{campaign}__{label.replace('/', '_')}"


class TrialRecorder:
    """Writes every rig message into the file of the trial it belongs to.

    Keyed samples go to their own trial; other messages (clock, gains,
    results) to the trial in progress. A sample of a trial already closed
    is counted in :attr:`late` and not written.
    """

    def __init__(self, directory, campaign: str, rig_id: str, logger):
        self.directory = Path(directory)
        self.campaign = campaign
        self.rig_id = rig_id
        self._logger = logger
        self._writers = {}  # label -> BagWriter
        self._current = None  # (trial id, label)
        self._closed = set()
        self._state = {}
        self._latched = {}
        self._announced_ns = 0
        self._samples = self._commands = 0
        self._finish_when_commands = None
        self._lock = threading.Lock()  # the identification worker records its results too
        self.late = 0
        self.recorded = 0
        self._topics = [TopicInfo(name, TOPIC_TYPE, RECORDED_QOS[name]) for name, TOPIC_TYPE in topics.TOPIC_TYPES.items()]

    def _writer(self, label):
        if label not in self._writers:
            path = self.directory / bag_name(self.campaign, label)
            custom = {"campaign": self.campaign, "population": label, "rig_id": self.rig_id}
            self._writers[label] = BagWriter(path, topics=self._topics, custom_data=custom, append=True)
            self._logger.info(f"recording population {label!r} into {path}")
        return self._writers[label]

    def record(self, topic: str, msg, log_ns: int, trial_id=None) -> None:
        """Record ``msg`` (a message or its serialized bytes) received at ``log_ns``."""
        data = msg if isinstance(msg, (bytes, bytearray)) else serialize_message(msg)
        with self._lock:
            if topic in _LATCHED:
                self._latched[topic] = data
            if topic == topics.TRIAL and not isinstance(msg, (bytes, bytearray)):
                self._announced_ns = log_ns
                self._on_announcement(msg)
            if self._current is None or (trial_id is not None and trial_id != self._current[0]):
                self.late += trial_id is not None and trial_id in self._closed
                return
            self._writers[self._current[1]].write(topic, data, log_ns)
            self.recorded += 1
            if topic == topics.ACTUATOR:
                self._commands += 1
                if self._finish_when_commands is not None and self._commands >= self._finish_when_commands:
                    self._end(self._current[0])

    def _on_announcement(self, msg):
        try:
            info = read_trial(msg)
        except MessageError:
            return
        if info.rig != self.rig_id or info.trial in self._closed:
            return
        self._state[info.trial] = info.state
        if info.state == "running" and (self._current is None or self._current[0] != info.trial):
            if self._current is not None:
                self._end(self._current[0])
            writer = self._writer(info.label)
            writer.start_trial(info.trial, population=info.label, index=info.index, samples=info.samples, seed=info.seed)
            self._current = (info.trial, info.label)
            # latched state (the gains) as it stands at the trial's start, so each file is self-contained
            for topic, data in self._latched.items():
                writer.write(topic, data, self._announced_ns)
            self._samples, self._commands, self._finish_when_commands = info.samples, 0, None

    def _end(self, trial_id, status=None, **info):
        label = self._current[1]
        state = self._state.pop(trial_id, "aborted")
        self._writers[label].end_trial(status or ("ok" if state == "complete" else "aborted"), **info)
        self._closed.add(trial_id)
        self._current = None

    def finish_trial(self, trial_id) -> None:
        """Close the trial's file once its result is recorded and its last command is in."""
        with self._lock:
            if self._current is None or self._current[0] != trial_id:
                return
            if self._commands >= self._samples:
                self._end(trial_id)
            else:
                self._finish_when_commands = self._samples

    def discard_trial(self, trial_id, reason: str) -> None:
        """Close the trial's file as ``invalid`` (the identifier will never identify it)."""
        with self._lock:
            if self._current is not None and self._current[0] == trial_id:
                self._end(trial_id, "invalid", reason=reason)

    def close(self) -> None:
        """Close every bag; a trial still open is ended as aborted."""
        with self._lock:
            if self._current is not None:
                self._state.setdefault(self._current[0], "aborted")
                self._end(self._current[0])
            for writer in self._writers.values():
                writer.close()
            self._writers.clear()
