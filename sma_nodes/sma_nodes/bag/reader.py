"""Reader of rig bags: checks a bag whole before use, then streams its messages.

``open_bag(DIR)`` refuses, each with one line naming the file and the problem:

* :class:`NotARigBagError` -- ``DIR`` has no ``metadata.yaml``, the file is not
  rosbag2 metadata, or the bag is not the rig's (no ``custom_data.rig_bag``);
* :class:`TruncatedBagError` -- a listed file ends before its MCAP footer;
* :class:`CorruptBagError` -- ``metadata.yaml`` cannot be parsed, a listed file is
  missing, is not MCAP, has a damaged footer, summary (CRC) or chunk (CRC,
  with ``verify=True``, the default), or disagrees with ``metadata.yaml``
  (message counts, topics, types).

MCAP files in ``DIR`` that ``metadata.yaml`` does not list (the trial that was
being recorded when the recorder died) do not stop the reading of the listed
ones; they are reported in :attr:`Bag.unlisted_files` and
``sma-rig bag repair DIR`` takes them in.
"""

import functools
import heapq
import importlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from . import yamlfmt
from .errors import BagError, CorruptBagError, NotARigBagError
from .mcapio import PARSE_ERRORS, FileCheck, check_file, verify_chunks
from .metadata import METADATA_FILE, BagMetadata, read_metadata
from .records import RIG_TRIAL, TrialRecord, trial_from_records
from .schema import split_type

__all__ = [
    "Bag",
    "BagMessage",
    "FileSummary",
    "TopicSummary",
    "decode",
    "message_class",
    "open_bag",
]


class BagMessage(NamedTuple):
    """One recorded message; unpacks as ``topic, type, data, log_time_ns, publish_time_ns``."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass(frozen=True)
class TopicSummary:
    """A topic of the bag: its type, message count and offered QoS profiles."""

    name: str
    type: str
    message_count: int
    qos: list
    type_description_hash: str


@dataclass(frozen=True)
class FileSummary:
    """A listed MCAP file of the bag and the trial it holds."""

    path: Path
    message_count: int
    starting_time_ns: int
    duration_ns: int
    trial: TrialRecord | None
    topic_counts: dict  # topic -> messages in this file
    chunk_indexes: tuple = field(default=(), repr=False)
    channels: dict = field(default_factory=dict, repr=False)  # channel id -> (topic, type)


def is_rig_bag(metadata: BagMetadata) -> bool:
    return bool(metadata.custom_data.get("rig_bag"))


def _file_trial(check: FileCheck, index: int) -> TrialRecord | None:
    return trial_from_records(
        check.records(RIG_TRIAL), check.path.name, index, check.statistics.message_count
    )


def _topic_counts(check: FileCheck) -> dict:
    counts: dict = {}
    for channel_id, count in check.statistics.channel_message_counts.items():
        channel = check.summary.channels.get(channel_id)
        if channel is not None:
            counts[channel.topic] = counts.get(channel.topic, 0) + count
    return counts


@dataclass(eq=False)
class Bag:
    """An opened, checked rig bag. Build it with :func:`open_bag`.

    ``custom_data``, ``topics`` (name -> :class:`TopicSummary`) and ``trials`` (the
    :class:`TrialRecord` of every file that has one) follow from the metadata and the files.
    """

    directory: Path
    metadata: BagMetadata
    files: list  # of FileSummary, as the metadata lists them
    unlisted_files: list  # the MCAP files in the directory the metadata does not list
    custom_data: dict = field(init=False)
    topics: dict = field(init=False)
    trials: list = field(init=False)

    def __post_init__(self):
        self.custom_data = dict(self.metadata.custom_data)
        self.topics = {
            t.name: TopicSummary(
                t.name,
                t.type,
                t.message_count,
                list(t.offered_qos_profiles),
                t.type_description_hash,
            )
            for t in self.metadata.topics
        }
        self.trials = [f.trial for f in self.files if f.trial is not None]

    @property
    def message_count(self) -> int:
        return self.metadata.message_count

    @property
    def starting_time_ns(self) -> int:
        return self.metadata.starting_time_ns

    @property
    def duration_ns(self) -> int:
        return self.metadata.duration_ns

    def check_topics(self, names: Iterable[str], where: str = "") -> None:
        """Refuse, in one line naming the bag and ``where``, names that are not its topics."""
        unknown = sorted(set(names) - set(self.topics))
        if unknown:
            raise BagError(
                f"{self.directory}: {where}no topic {', '.join(unknown)} in the bag "
                f"(it has {', '.join(self.topics)})"
            )

    def messages(
        self, topics: Iterable[str] | None = None, trials: Iterable | None = None
    ) -> Iterator[BagMessage]:
        """Messages in log-time order across files, optionally of some topics and trial ids only.

        Chunk CRCs are checked as chunks are read; a damaged one raises
        :class:`CorruptBagError` naming the file.
        """
        wanted = None
        if topics is not None:
            wanted = [topics] if isinstance(topics, str) else list(topics)
            self.check_topics(wanted)
        files = [f for f in self.files if f.message_count]
        if trials is not None:
            ids = {str(t) for t in ([trials] if isinstance(trials, (str, int)) else trials)}
            known = {t.trial_id for t in self.trials}
            if ids - known:
                raise BagError(
                    f"{self.directory}: no trial {', '.join(sorted(ids - known))} in the bag"
                )
            files = [f for f in files if f.trial is not None and f.trial.trial_id in ids]
        if wanted is not None:
            files = [f for f in files if any(f.topic_counts.get(t) for t in wanted)]
        files.sort(key=lambda f: f.starting_time_ns)
        return self._generate(files, wanted)

    def _generate(self, files: list, wanted) -> Iterator[BagMessage]:
        group: list = []
        group_end = -1
        for f in files:
            if group and f.starting_time_ns > group_end:
                yield from self._merge(group, wanted)
                group = []
            group.append(f)
            group_end = max(group_end, f.starting_time_ns + f.duration_ns)
        if group:
            yield from self._merge(group, wanted)

    def _merge(self, group: list, wanted) -> Iterator[BagMessage]:
        if len(group) == 1:
            return _iter_file(group[0], wanted)
        return heapq.merge(*(_iter_file(f, wanted) for f in group), key=lambda m: m.log_time_ns)

    def decode(self, message: BagMessage) -> object:
        """The rclpy message object of a :class:`BagMessage`."""
        return decode(message.type, message.data)

    def __repr__(self) -> str:
        return (
            f"Bag({str(self.directory)!r}, {len(self.files)} file(s), {len(self.trials)} trial(s), "
            f"{self.message_count} messages)"
        )


def _iter_file(summary: FileSummary, wanted) -> Iterator[BagMessage]:
    """Messages of one file in log-time order.

    Fast path: when the file's chunks do not overlap in time (what the writer
    produces), read them in time order and sort each chunk's messages (stable,
    so equal times keep file order), skipping chunks without a wanted channel.
    Otherwise let ``mcap``'s reader do the general merge.
    """
    path = summary.path
    chunks = sorted(
        summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)
    )
    ordered = all(a.message_end_time <= b.message_start_time for a, b in zip(chunks, chunks[1:]))
    channels = summary.channels
    ids = None if wanted is None else {i for i, (topic, _) in channels.items() if topic in wanted}
    try:
        with open(path, "rb") as stream:
            if not ordered or not channels:
                reader = SeekingReader(stream, validate_crcs=True)
                for schema, channel, message in reader.iter_messages(
                    topics=wanted, log_time_order=True
                ):
                    yield BagMessage(
                        channel.topic,
                        schema.name if schema else "",
                        message.data,
                        message.log_time,
                        message.publish_time,
                    )
                return
            for index in chunks:
                if (
                    ids is not None
                    and index.message_index_offsets
                    and not ids & set(index.message_index_offsets)
                ):
                    continue
                stream.seek(index.chunk_start_offset + 9)
                chunk = Chunk.read(ReadDataStream(stream))
                messages = [
                    r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)
                ]
                messages.sort(key=_log_time)
                for message in messages:
                    channel_id = message.channel_id
                    if ids is not None and channel_id not in ids:
                        continue
                    topic, type_name = channels[channel_id]
                    yield BagMessage(
                        topic, type_name, message.data, message.log_time, message.publish_time
                    )
    except PARSE_ERRORS as exc:
        raise CorruptBagError(f"{path}: message data is damaged ({exc})") from None


def _log_time(message: Message) -> int:
    return message.log_time


def _disagree(path: Path, holds: str, says: str) -> CorruptBagError:
    """A file and ``metadata.yaml`` that disagree, each fact said alike."""
    return CorruptBagError(f"{path}: {holds}, {METADATA_FILE} says {says}")


def open_bag(directory: str | Path, *, verify: bool = True) -> Bag:
    """Open and check a rig bag directory.

    ``verify`` also reads every chunk once to check its CRC (about the cost of
    reading the files); without it only the footers, summaries and metadata
    records are read, and chunk damage shows up when messages are read.
    """
    directory = Path(directory)
    metadata = read_metadata(directory)
    meta_path = directory / METADATA_FILE
    if not is_rig_bag(metadata):
        raise NotARigBagError(
            f"{meta_path}: a rosbag2 bag, but not the rig's (custom_data has no rig_bag key)"
        )
    topics = {t.name: t for t in metadata.topics}
    files = []
    totals = {name: 0 for name in topics}
    for index, entry in enumerate(metadata.files):
        path = directory / Path(entry.path).name
        if not path.is_file():
            raise CorruptBagError(f"{meta_path} lists {entry.path}, which does not exist")
        try:
            check = check_file(path)
            if verify:
                verify_chunks(check)
        except CorruptBagError as exc:
            raise type(exc)(
                f"{exc}; `sma-rig bag repair {directory}` recovers what is left"
            ) from None
        stats = check.statistics
        if stats.message_count != entry.message_count:
            repair = "(run `sma-rig bag repair`)"
            raise _disagree(
                path, f"holds {stats.message_count} messages", f"{entry.message_count} {repair}"
            )
        for channel in check.summary.channels.values():
            known = topics.get(channel.topic)
            schema = check.summary.schemas[channel.schema_id]
            if known is None:
                raise CorruptBagError(f"{path}: topic {channel.topic} is not in {METADATA_FILE}")
            if schema.name != known.type:
                raise _disagree(path, f"topic {channel.topic} has type {schema.name}", known.type)
        counts = _topic_counts(check)
        for name, count in counts.items():
            totals[name] += count
        files.append(
            FileSummary(
                path=path,
                message_count=entry.message_count,
                starting_time_ns=entry.starting_time_ns,
                duration_ns=entry.duration_ns,
                trial=_file_trial(check, index),
                topic_counts=counts,
                chunk_indexes=tuple(check.summary.chunk_indexes),
                channels={
                    c.id: (c.topic, check.summary.schemas[c.schema_id].name)
                    for c in check.summary.channels.values()
                },
            )
        )
    for name, topic in topics.items():
        if totals[name] != topic.message_count:
            raise CorruptBagError(
                f"{meta_path}: topic {name} has {topic.message_count} messages, "
                f"the files hold {totals[name]} (run `sma-rig bag repair`)"
            )
    listed = {Path(f.path).name for f in metadata.files}
    unlisted = sorted(p for p in directory.glob("*.mcap") if p.name not in listed)
    return Bag(directory, metadata, files, unlisted)


@functools.cache
def message_class(type_name: str) -> type:
    """The rclpy class of ``pkg/msg/Type`` (or of a service, ``pkg/srv/Type``), imported from the
    installed package."""
    pkg, ns, base = split_type(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{ns}"), base)
    except (ImportError, AttributeError):
        raise BagError(
            f"message type {type_name} is not installed (no {pkg}.{ns}.{base})"
        ) from None


def decode(type_name: str, data: bytes | memoryview) -> object:
    """Deserialize CDR bytes of ``type_name`` with rclpy."""
    from rclpy.serialization import deserialize_message

    cls = message_class(type_name)
    try:
        return deserialize_message(bytes(data), cls)
    except Exception as exc:  # rclpy raises plain exceptions from C
        raise BagError(f"cannot decode a {type_name} message ({exc})") from None


def parse_qos_text(text: str) -> list:
    """The profile list of an MCAP channel's ``offered_qos_profiles`` string."""
    value = yamlfmt.load(text) if text.strip() else []
    return value if isinstance(value, list) else []
