"""Crash-safe writer of rig bags: rosbag2's MCAP layout, one file per trial.

Layout of a bag directory ``DIR`` written as ``BagWriter(DIR, name, topics, custom_data)``::

    DIR/metadata.yaml     rosbag2 metadata, version 9 (see .metadata)
    DIR/<name>_0.mcap     trial 0
    DIR/<name>_1.mcap     trial 1, ...

**Trial splitting.** ``start_trial(trial_id, **info)`` opens the next file and
writes its header and the ``rig_trial`` (``event: start``), ``rig_bag`` and
``rosbag2`` MCAP Metadata records (see :mod:`.records`), small ones first. ``write`` appends
messages to it. ``end_trial(status, **info)`` writes the ``rig_trial`` ``end``
record and the final ``rosbag2`` record, then closes the file properly (data
end, summary with schemas, channels, statistics, chunk and metadata indexes,
summary offsets, footer), fsyncs it, and only then rewrites ``metadata.yaml``
atomically (temporary file, fsync, ``os.replace``, fsync of the directory) to
list it. ``metadata.yaml`` exists from the constructor on (with no files) and
only ever lists closed files, so at any instant the bag on disk is a complete,
readable rosbag2 bag of the trials that have ended. A SIGKILL or power cut
loses the trial in progress only: its file is left without a footer and is not
listed; :func:`~sma_nodes.bag.repair.repair_bag` recovers its complete chunks.

**Durability inside a trial.** Messages are grouped in MCAP chunks (768 KiB as
in rosbag2, chunk CRCs on, no compression by default). A chunk is written when
it is full and at least every ``flush_interval_s`` of wall time (default 1 s),
so a crash loses at most about that much of the trial in progress. ``flush()``
forces it. Messages take a channel per topic, a per-topic ``sequence`` that
runs over the whole bag, and ``publish_time = log_time`` unless given.

The write path is cheap: a dict lookup, the CDR length walk (see
:mod:`.cdr`), counters and ``mcap``'s record packing; no rclpy. It takes CDR
bytes already serialized (by ``rclpy.serialization.serialize_message`` or
anything else). A writer is meant for one thread; it holds an ``flock`` on the
bag directory while open, so ``repair_bag`` refuses a bag being recorded.
"""

import os
import time
from collections.abc import Callable, Iterable
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from ..core.support.errors import prefixed
from . import yamlfmt
from .cdr import CdrError, length_function
from .errors import BagError
from .mcapio import CHUNK_SIZE, LIBRARY, PROFILE, make_writer
from .metadata import (
    METADATA_FILE,
    BagMetadata,
    FileEntry,
    TopicEntry,
    lock_bag,
    write_metadata,
)
from .qos import QosLike, qos_list
from .records import (
    LABEL_KEY,
    RESERVED_TRIAL_KEYS,
    RIG_BAG,
    RIG_BAG_FORMAT,
    RIG_TRIAL,
    ROSBAG2,
    TrialRecord,
    end_record,
    stringify,
    trial_from_records,
)
from .schema import check_type_hash, message_type, split_type

__all__ = ["BagWriter", "TopicInfo"]

_BAD_NAME_CHARS = set("/\\\0")


@dataclass(frozen=True)
class TopicInfo:
    """A topic of the bag.

    ``type`` is ``pkg/msg/Type``; its schema text and RIHS01 hash are read from
    the installed interface files unless both ``definition`` (``ros2msg`` full
    text) and ``type_hash`` are given. ``qos`` is the offered profile (a
    mapping, an ``rclpy.qos.QoSProfile``, a list of those, or None for
    ``rclcpp::QoS(10)``).
    """

    name: str
    type: str
    qos: QosLike = None
    definition: str | None = None
    type_hash: str | None = None


@dataclass
class _Topic:
    entry: TopicEntry
    encoding: str
    definition: str
    qos_text: str
    length: Callable | None  # exact CDR length of a message, None if not walkable


@dataclass(slots=True, eq=False)
class _Trial:
    """The trial being written: its file and what has gone into it."""

    trial_id: str
    label: str
    index: int
    path: Path
    stream: BinaryIO
    mcap: Any  # the file's MCAP writer
    ntopics: InitVar[int]
    start_record: dict  # the rig_trial start record written at the file's head
    add: Callable = field(init=False)  # mcap.add_message, looked up once
    counts: list = field(init=False)  # messages per topic
    first: int | None = field(init=False, default=None)  # log times of the first and last
    last: int | None = field(init=False, default=None)
    count: int = field(init=False, default=0)
    last_flush: int = field(init=False)

    def __post_init__(self, ntopics: int) -> None:
        self.add = self.mcap.add_message
        self.counts = [0] * ntopics
        self.last_flush = time.monotonic_ns()


def _trial_record_info(info: dict, where: str) -> dict:
    """The caller's extra trial keys as record strings; reserved keys are refused."""
    clash = sorted(set(info) & RESERVED_TRIAL_KEYS)
    if clash:
        raise BagError(f"{where}: {', '.join(clash)} are reserved record keys")
    with prefixed("", ValueError, BagError):
        return stringify(info, where)


class BagWriter:
    """Write a rig bag; see the module docstring for the layout and crash behaviour.

    Parameters
    ----------
    directory : path
        The bag directory. It is created; an existing one must be empty (unless ``append``).
    name : str, optional
        File name stem (files are ``<name>_<k>.mcap``); default: the directory's name.
    topics : list of TopicInfo
        Every topic the bag will hold (each file declares all of them).
    custom_data : dict, optional
        Written to ``custom_data`` (values as strings) next to ``rig_bag: "1"``;
        the rig puts ``campaign`` and the population's label (key ``population``) there.
    append : bool
        Continue an existing rig bag of the same label and topics (a
        resumed campaign): a file cut by a crash is repaired first (its trial
        marked aborted), new trials get the next file numbers.
    flush_interval_s : float or None
        Longest wall time a written message may stay in memory (None: only full chunks).
    chunk_size : int
        MCAP chunk size in bytes.
    compression : {'none', 'zstd', 'lz4'}
        MCAP chunk compression (the bag's ``compression_format`` stays empty,
        as with rosbag2's MCAP storage presets).
    trim_cdr : bool
        Cut each message to its exact CDR length and refuse bytes too short for
        the topic's type (see :mod:`.cdr`: rclpy's ``serialize_message`` returns
        trailing garbage that rosbags rejects). About 3 us per JointState.
    """

    def __init__(
        self,
        directory: str | Path,
        name: str | None = None,
        topics: Iterable[TopicInfo] = (),
        custom_data: dict | None = None,
        *,
        flush_interval_s: float | None = 1.0,
        chunk_size: int = CHUNK_SIZE,
        compression: str = "none",
        trim_cdr: bool = True,
        append: bool = False,
    ):
        self._dir = Path(directory)
        self._name = self._dir.name if name is None else name
        if not self._name or set(self._name) & _BAD_NAME_CHARS:
            raise BagError(f"bag name {self._name!r} is not a plain file name stem")
        if compression not in ("none", "zstd", "lz4"):
            raise BagError(f"compression {compression!r} is not one of none, zstd, lz4")
        if chunk_size < 1024:
            raise BagError(f"chunk_size {chunk_size} is below 1024 bytes")
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise BagError(f"flush_interval_s {flush_interval_s!r} must be positive or None")
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._flush_ns = None if flush_interval_s is None else int(flush_interval_s * 1e9)
        self._topics: list = []
        self._index: dict = {}
        for topic in topics:
            self._add_topic(topic)
        if not self._topics:
            raise BagError("a bag needs at least one topic")
        self._lengths = [t.length if trim_cdr else None for t in self._topics]
        custom = {} if custom_data is None else dict(custom_data)
        with prefixed("", ValueError, BagError):
            custom = stringify(custom, "custom_data")
        if custom.get("rig_bag", RIG_BAG_FORMAT) != RIG_BAG_FORMAT:
            raise BagError(f"custom_data rig_bag is reserved (it is {RIG_BAG_FORMAT!r})")
        custom["rig_bag"] = RIG_BAG_FORMAT
        self._custom = custom
        self._sequence = [0] * len(self._topics)
        self._files: list = []
        self._trials: list = []
        self._trial: _Trial | None = None
        self._closed = False
        if self._dir.exists():
            if not self._dir.is_dir():
                raise BagError(f"{self._dir} exists and is not a directory")
            if append and (self._dir / METADATA_FILE).is_file():
                self._resume()
            elif any(self._dir.iterdir()):
                raise BagError(
                    f"{self._dir} already exists and is not empty; "
                    "a bag is never written over another"
                )
        self._dir.mkdir(parents=True, exist_ok=True)
        self._lock = lock_bag(self._dir, f"{self._dir} is being written by another process")
        try:
            write_metadata(self._dir, self._metadata())
        except BaseException:
            self._lock.release()
            raise

    def _resume(self):
        """Continue an existing rig bag of the same topics: mend a cut file first, keep every closed one."""
        from .reader import open_bag
        from .repair import repair_bag

        repair_bag(self._dir)
        bag = open_bag(self._dir)
        if bag.custom_data.get(LABEL_KEY, "") != self._custom.get(LABEL_KEY, ""):
            raise BagError(
                f"{self._dir} holds population {bag.custom_data.get(LABEL_KEY)!r}, "
                f"not {self._custom.get(LABEL_KEY)!r}"
            )
        counts = {name: t.message_count for name, t in bag.topics.items()}
        if set(counts) != set(self._index):
            raise BagError(f"{self._dir} records other topics than this writer")
        for topic in self._topics:
            topic.entry.message_count = counts[topic.entry.name]
        self._files = list(bag.metadata.files)
        self._trials = list(bag.trials)

    # --- set-up -----------------------------------------------------------------

    def _add_topic(self, topic) -> None:
        if not isinstance(topic, TopicInfo):
            raise BagError(f"topic {topic!r} is not a TopicInfo")
        where = f"topic {topic.name!r}"
        if not isinstance(topic.name, str) or not topic.name.startswith("/") or len(topic.name) < 2:
            raise BagError(f"{where}: a topic name is absolute, like /rig/sensors")
        if topic.name in self._index:
            raise BagError(f"{where} is declared twice")
        pkg, ns, base = split_type(topic.type)
        type_name = f"{pkg}/{ns}/{base}"
        if topic.definition is not None and topic.type_hash is not None:
            definition, encoding = topic.definition, "ros2msg"
            type_hash = check_type_hash(topic.type_hash, where)
        else:
            known = message_type(type_name)
            definition, encoding = known.definition, known.encoding
            type_hash = (
                known.type_hash
                if topic.type_hash is None
                else check_type_hash(topic.type_hash, where)
            )
            if topic.definition is not None:
                definition = topic.definition
        qos = qos_list(topic.qos, where)
        self._index[topic.name] = len(self._topics)
        self._topics.append(
            _Topic(
                entry=TopicEntry(
                    name=topic.name,
                    type=type_name,
                    offered_qos_profiles=qos,
                    type_description_hash=type_hash,
                ),
                encoding=encoding,
                definition=definition,
                qos_text=yamlfmt.dump(qos),
                length=length_function(type_name, definition) if encoding == "ros2msg" else None,
            )
        )

    def _metadata(self, extra: FileEntry | None = None) -> BagMetadata:
        files = list(self._files) + ([extra] if extra is not None else [])
        topics = [TopicEntry(**vars(t.entry)) for t in self._topics]
        return BagMetadata(topics=topics, files=files, custom_data=dict(self._custom))

    # --- public API -------------------------------------------------------------

    @property
    def directory(self) -> Path:
        return self._dir

    @property
    def trials(self) -> list:
        """TrialRecord of every ended trial, in order."""
        return list(self._trials)

    @property
    def in_trial(self) -> bool:
        return self._trial is not None

    def start_trial(self, trial_id: object, **info: object) -> Path:
        """Open the next file for trial ``trial_id``; returns its path.

        ``label`` in ``info`` overrides the bag's label (``custom_data['population']``); every
        other keyword is kept (as a string) in the ``rig_trial`` start record.
        """
        self._check_open()
        if self._trial is not None:
            raise BagError(
                f"{self._dir}: trial {self._trial.trial_id} is still in progress; "
                "end_trial() it first"
            )
        label = str(info.pop("label", self._custom.get(LABEL_KEY, "")))
        extra = _trial_record_info(info, "start_trial")
        index = len(self._files)
        path = self._dir / f"{self._name}_{index}.mcap"
        while path.exists():  # a resumed bag can hold a file a crash left too short to repair
            index += 1
            path = self._dir / f"{self._name}_{index}.mcap"
        stream = open(path, "xb")
        try:
            mcap = make_writer(stream, self._chunk_size, self._compression)
            mcap.start(profile=PROFILE, library=LIBRARY)
            schema_ids: dict = {}
            for number, topic in enumerate(self._topics, start=1):
                entry = topic.entry
                if entry.type not in schema_ids:
                    schema_ids[entry.type] = mcap.register_schema(
                        name=entry.type,
                        encoding=topic.encoding,
                        data=topic.definition.encode("utf-8"),
                    )
                channel_id = mcap.register_channel(
                    topic=entry.name,
                    message_encoding=entry.serialization_format,
                    schema_id=schema_ids[entry.type],
                    metadata={
                        "offered_qos_profiles": topic.qos_text,
                        "topic_type_hash": entry.type_description_hash,
                    },
                )
                assert channel_id == number
            trial_id_text = str(trial_id)
            opening = FileEntry(path.name, 0, 0, 0)
            # Small records first: a file cut short keeps the trial's identity.
            start = {
                "event": "start",
                "trial_id": trial_id_text,
                LABEL_KEY: label,
                "file_index": str(index),
                "status": "recording",
                "wall_time_ns": str(time.time_ns()),
                **extra,
            }
            mcap.add_metadata(RIG_TRIAL, start)
            mcap.add_metadata(
                RIG_BAG, {**self._custom, "rig_bag_name": self._name, "rig_file_index": str(index)}
            )
            mcap.add_metadata(ROSBAG2, self._rosbag2_record(self._metadata(opening)))
            stream.flush()
        except BaseException:
            stream.close()
            path.unlink(missing_ok=True)
            raise
        self._trial = _Trial(
            trial_id_text, label, index, path, stream, mcap, len(self._topics), start
        )
        return path

    def write(
        self,
        topic: str,
        data: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        exact_length: bool = False,
    ) -> None:
        """Append one serialized (CDR) message of ``topic`` to the trial in progress.

        ``exact_length``: ``data`` is exactly one message as DDS delivered it (a
        raw subscription's take), so the length walk of ``trim_cdr`` is skipped.
        """
        trial = self._trial
        if trial is None:
            self._check_open()
            raise BagError(
                f"{self._dir}: write({topic!r}) outside a trial; call start_trial() first"
            )
        index = self._index.get(topic)
        if index is None:
            raise BagError(
                f"{self._dir}: topic {topic!r} was not declared "
                f"(declared: {', '.join(self._index)})"
            )
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(
                f"{self._dir}: message data of {topic!r} must be bytes, not {type(data).__name__}"
            )
        length = None if exact_length else self._lengths[index]
        if length is not None:
            try:
                end = length(data)
            except CdrError as exc:
                raise BagError(
                    f"{self._dir}: a message of {topic!r} is not a CDR "
                    f"{self._topics[index].entry.type} ({exc})"
                ) from None
            if end < len(data):
                data = bytes(data[:end])
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if not (0 <= log_time_ns < 1 << 64 and 0 <= publish_time_ns < 1 << 64):
            raise BagError(f"{self._dir}: message times must be non-negative 64-bit nanoseconds")
        sequence = self._sequence[index] = (self._sequence[index] + 1) & 0xFFFFFFFF
        trial.add(index + 1, log_time_ns, data, publish_time_ns, sequence)
        trial.counts[index] += 1
        trial.count += 1
        if trial.first is None or log_time_ns < trial.first:
            trial.first = log_time_ns
        if trial.last is None or log_time_ns > trial.last:
            trial.last = log_time_ns
        if self._flush_ns is not None and time.monotonic_ns() - trial.last_flush >= self._flush_ns:
            self.flush()

    def flush(self, fsync: bool = False) -> None:
        """Write the chunk in progress and hand everything to the OS (fsync if asked)."""
        trial = self._trial
        if trial is None:
            return
        trial.mcap.flush()
        if fsync:
            os.fsync(trial.stream.fileno())
        trial.last_flush = time.monotonic_ns()

    def end_trial(self, status: str = "ok", **info: object) -> TrialRecord:
        """Close the trial's file (summary, statistics, indexes, fsync), then relist it in metadata.yaml."""
        trial = self._trial
        if trial is None:
            self._check_open()
            raise BagError(f"{self._dir}: end_trial() without a trial in progress")
        if not isinstance(status, str) or not status or status == "recording":
            raise BagError(f"end_trial: status {status!r} is not a final status such as 'ok'")
        extra = _trial_record_info(info, "end_trial")
        first = trial.first if trial.first is not None else 0
        last = trial.last if trial.last is not None else 0
        entry = FileEntry(trial.path.name, first, last - first, trial.count)
        try:
            trial.mcap.flush()
            record = end_record(
                trial.trial_id,
                trial.label,
                trial.index,
                status,
                trial.count,
                None if trial.first is None else first,
                None if trial.last is None else last,
                **extra,
            )
            trial.mcap.add_metadata(RIG_TRIAL, record)
            for topic, count in zip(self._topics, trial.counts):
                topic.entry.message_count += count
            trial.mcap.add_metadata(ROSBAG2, self._rosbag2_record(self._metadata(entry)))
            trial.mcap.finish()
            trial.stream.flush()
            os.fsync(trial.stream.fileno())
        finally:
            trial.stream.close()
            self._trial = None
        self._files.append(entry)
        write_metadata(self._dir, self._metadata())
        # what a reader finds in the file: the trial read off the records just written
        done = trial_from_records(
            [trial.start_record, record], entry.path, trial.index, trial.count
        )
        assert done is not None  # the file has its start and end records
        self._trials.append(done)
        return done

    def close(self) -> None:
        """End a trial still in progress as ``aborted`` and finish the bag. Idempotent."""
        if self._closed:
            return
        try:
            if self._trial is not None:
                self.end_trial("aborted")
        finally:
            self._closed = True
            self._lock.release()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._trial is not None and exc_type is not None and not self._closed:
            reason = f"{exc_type.__name__}: {exc}"[:200]
            try:
                self.end_trial("aborted", reason=reason)
            finally:
                self._closed = True
                self._lock.release()
            return
        self.close()

    # --- helpers ------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self._dir}: the bag writer is closed")

    @staticmethod
    def _rosbag2_record(metadata: BagMetadata) -> dict:
        return {"serialized_metadata": metadata.serialized(), "ROS_DISTRO": metadata.ros_distro}

    def __repr__(self) -> str:
        state = (
            "closed"
            if self._closed
            else (f"in trial {self._trial.trial_id}" if self._trial else "open")
        )
        return f"BagWriter({str(self._dir)!r}, {len(self._files)} file(s), {state})"
