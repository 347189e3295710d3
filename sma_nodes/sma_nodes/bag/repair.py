"""Repair of a rig bag after a crash: recover what is whole, relist it in ``metadata.yaml``.

``repair_bag(DIR)`` looks at every MCAP file of the bag -- the ones
``metadata.yaml`` lists and the ``*.mcap`` files it does not (the trial being
recorded when the recorder died is never listed) -- and then:

* a **sound** file (footer, summary CRC, every chunk CRC) is kept as it is;
* a **cut or damaged** file (no footer or summary, a bad chunk CRC) is read
  front to back and **rewritten** with every complete message still in it (the
  messages of every whole chunk whose CRC holds), its schemas, channels and
  metadata records, and a proper summary. A ``rig_trial`` end record is added
  with ``repaired: "1"`` and a ``repair_note``; its ``status`` is ``aborted``
  for a trial that had not ended (no end record), ``damaged`` for an ended
  trial that lost chunks, and unchanged otherwise. The new file replaces the
  old one atomically (written beside it, fsynced, renamed);
* a cut file with **no complete message** is **deleted**, and its trial id is
  added to ``custom_data.rig_dropped_trials`` (comma-separated). Such a file is
  a trial that died before its first chunk was written (within about a second
  of its start): it holds no data, only a header and the start record. Keeping
  it as an empty ``aborted`` trial would put a file with no messages -- and no
  meaningful start time -- in ``metadata.yaml`` for no gain, while the trial
  id in ``custom_data`` keeps the fact that it was attempted;
* a file that is not an MCAP file, or not one of the rig's, is left alone and
  unlisted (``ignored``); a listed file that no longer exists is unlisted
  (``missing``).

Finally ``metadata.yaml`` is rebuilt from the files themselves (file times and
counts from their statistics, topics from their channels: type from the
schema, QoS and type hash from the channel metadata) and rewritten atomically
if it changed. Topics and ``custom_data`` of the old ``metadata.yaml`` are kept;
without one (lost or unparsable), ``custom_data`` comes from the files'
``rig_bag`` records. Repair is idempotent: on a sound bag it changes nothing.
Afterwards :func:`~sma_nodes.bag.reader.open_bag`, rosbags and ``ros2 bag`` read
the whole bag.
"""

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..core.support.atomic import atomic_file, fsync_directory
from .errors import BagError, CorruptBagError, NotARigBagError
from .mcapio import (
    CHUNK_SIZE,
    LIBRARY,
    PROFILE,
    ScanResult,
    check_file,
    make_writer,
    scan_file,
    verify_chunks,
)
from .metadata import (
    METADATA_FILE,
    ROS_DISTRO,
    BagMetadata,
    FileEntry,
    TopicEntry,
    bag_directory,
    lock_bag,
    read_metadata,
    write_metadata,
)
from .reader import parse_qos_text
from .records import LABEL_KEY, RIG_BAG, RIG_TRIAL, ROSBAG2, end_record

__all__ = ["FileRepair", "RepairReport", "repair_bag"]

_INDEX = re.compile(r"_(\d+)\.mcap\Z")


@dataclass
class FileRepair:
    """What repair did with one file."""

    file: str
    action: str  # 'kept', 'relisted', 'rewritten', 'dropped', 'ignored', 'missing'
    problem: str = ""
    message_count: int = 0  # messages in the file after repair
    chunks_damaged: int = 0
    bytes_discarded: int = 0  # unreadable bytes at the end of a cut file
    trial_id: str = ""
    status: str = ""  # trial status after repair

    def line(self) -> str:
        text = f"{self.file}: {self.action}"
        if self.trial_id:
            text += f" (trial {self.trial_id}"
            text += f", {self.status})" if self.status else ")"
        if self.action in ("kept", "relisted", "rewritten"):
            text += f", {self.message_count} messages"
        if self.problem:
            text += f"; {self.problem}"
        if self.chunks_damaged:
            text += f"; {self.chunks_damaged} damaged chunk(s) left out"
        if self.bytes_discarded:
            text += f"; {self.bytes_discarded} unreadable trailing bytes discarded"
        return text


@dataclass
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    directory: Path
    files: list = field(default_factory=list)
    metadata_rewritten: bool = False
    message_count: int = 0
    trial_count: int = 0

    @property
    def changed(self) -> bool:
        return self.metadata_rewritten or any(f.action != "kept" for f in self.files)

    @property
    def dropped_trials(self) -> list:
        """The trial ids (a file's name where it had none) of the files dropped, in order."""
        return [f.trial_id or f.file for f in self.by_action("dropped")]

    def by_action(self, action: str) -> list:
        return [f for f in self.files if f.action == action]

    def lines(self) -> list:
        head = (
            f"{self.directory}: "
            + ("repaired" if self.changed else "nothing to repair")
            + f"; {self.trial_count} file(s), {self.message_count} messages listed in {METADATA_FILE}"
        )
        out = [head]
        out += ["  " + f.line() for f in self.files if f.action != "kept" or not self.changed]
        if self.metadata_rewritten:
            out.append(f"  {METADATA_FILE}: rewritten")
        return out

    def __str__(self) -> str:
        return "\n".join(self.lines())


@dataclass
class _Kept:
    path: Path
    entry: FileEntry
    channels: list  # mcap Channel records
    schemas: dict  # id -> Schema
    channel_counts: dict  # channel id -> count
    metadata: list  # (name, dict)
    scan: ScanResult | None = None  # set for files to rewrite
    repair: FileRepair | None = None


def _sort_key(path: Path):
    match = _INDEX.search(path.name)
    return (int(match.group(1)) if match else 1 << 62, path.name)


def _trial_records(metadata: list) -> tuple:
    starts = [d for name, d in metadata if name == RIG_TRIAL and d.get("event") == "start"]
    ends = [d for name, d in metadata if name == RIG_TRIAL and d.get("event") == "end"]
    return (starts[0] if starts else None), (ends[-1] if ends else None)


def _is_rig_file(metadata: list) -> bool:
    return any(name in (RIG_BAG, RIG_TRIAL) for name, _ in metadata)


def _custom_from_files(kept: list) -> dict:
    for item in kept:
        for name, data in item.metadata:
            if name == RIG_BAG and data.get("rig_bag"):
                return {
                    k: v for k, v in data.items() if k not in ("rig_bag_name", "rig_file_index")
                }
    return {}


def repair_bag(directory: str | Path) -> RepairReport:
    """Repair a rig bag in place; see the module docstring. Returns what was done.

    Raises :class:`NotARigBagError` for a directory that holds neither a rig
    bag's ``metadata.yaml`` nor rig MCAP files (a foreign bag is never touched).
    """
    directory = bag_directory(directory)
    meta_path = directory / METADATA_FILE
    old: BagMetadata | None = None
    old_text = None
    try:
        old = read_metadata(directory)
        old_text = meta_path.read_text(encoding="utf-8")
    except NotARigBagError:
        if meta_path.is_file():
            raise
    except CorruptBagError:
        old = None  # rebuilt from the files
    if old is not None and not old.custom_data.get("rig_bag"):
        raise NotARigBagError(
            f"{meta_path}: a rosbag2 bag, but not the rig's "
            "(custom_data has no rig_bag key); not repairing it"
        )

    lock = lock_bag(
        directory,
        f"{directory} is being recorded (its writer holds the bag's lock); "
        "repair it once the recording has stopped",
    )
    try:
        return _repair(directory, old, old_text)
    finally:
        lock.release()


def _repair(directory: Path, old: BagMetadata | None, old_text: str | None) -> RepairReport:
    report = RepairReport(directory)
    # Temporary files of an atomic write that was itself interrupted: never data.
    for stale in [*directory.glob(".*.mcap.repair"), directory / f".{METADATA_FILE}.tmp"]:
        if stale.is_file():
            stale.unlink()
    listed = [Path(f.path).name for f in old.files] if old is not None else []
    candidates: list = []
    for name in listed:
        if (directory / name).is_file():
            candidates.append(directory / name)
        else:
            report.files.append(FileRepair(name, "missing", "listed but not on disk; unlisted"))
    candidates += sorted(
        (p for p in directory.glob("*.mcap") if p.name not in listed and p.is_file()), key=_sort_key
    )

    kept: list = []
    for path in candidates:
        is_listed = path.name in listed
        try:
            check = check_file(path)
            verify_chunks(check)
        except CorruptBagError as exc:  # TruncatedBagError included
            problem = str(exc)
            if problem.startswith(str(path)):
                problem = problem[len(str(path)) :].lstrip(": ")
            item = _salvage(path, problem, is_listed, report)
            if item is not None:
                kept.append(item)
            continue
        if not is_listed and not _is_rig_file(check.metadata):
            report.files.append(FileRepair(path.name, "ignored", "not a file of a rig bag"))
            continue
        stats = check.statistics
        entry = FileEntry(
            path.name,
            stats.message_start_time if stats.message_count else 0,
            (stats.message_end_time - stats.message_start_time) if stats.message_count else 0,
            stats.message_count,
        )
        start, end = _trial_records(check.metadata)
        repair = FileRepair(
            path.name,
            "kept" if is_listed else "relisted",
            "" if is_listed else f"not listed in {METADATA_FILE}",
            message_count=stats.message_count,
            trial_id=(start or end or {}).get("trial_id", ""),
            status=(end or {}).get("status", "recording" if start else ""),
        )
        report.files.append(repair)
        kept.append(
            _Kept(
                path,
                entry,
                list(check.summary.channels.values()),
                dict(check.summary.schemas),
                dict(stats.channel_message_counts),
                check.metadata,
                repair=repair,
            )
        )

    custom = dict(old.custom_data) if old is not None else _custom_from_files(kept)
    if not custom.get("rig_bag"):
        if not kept and not report.dropped_trials:
            raise NotARigBagError(
                f"{directory} is not a bag: it has no {METADATA_FILE} "
                "and no MCAP files of a rig bag"
            )
        custom["rig_bag"] = "1"
    if report.dropped_trials:
        before = [t for t in custom.get("rig_dropped_trials", "").split(",") if t]
        custom["rig_dropped_trials"] = ",".join(
            before + [t for t in report.dropped_trials if t not in before]
        )

    topics = _topics(old, kept)
    files = [item.entry for item in kept]
    metadata = BagMetadata(
        topics=topics,
        files=files,
        custom_data=custom,
        ros_distro=(old.ros_distro if old is not None and old.ros_distro else ROS_DISTRO),
    )

    for n, item in enumerate(kept):
        if item.scan is not None:
            partial = BagMetadata(
                topics=topics,
                files=files[: n + 1],
                custom_data=custom,
                ros_distro=metadata.ros_distro,
            )
            _rewrite(item, partial)

    text = metadata.to_yaml()
    if text != old_text:
        write_metadata(directory, metadata)
        report.metadata_rewritten = True
    report.message_count = metadata.message_count
    report.trial_count = len(files)
    return report


def _salvage(path: Path, problem: str, is_listed: bool, report: RepairReport) -> _Kept | None:
    scan = scan_file(path)
    if scan.header is None:
        report.files.append(FileRepair(path.name, "ignored", f"{problem}; left alone"))
        return None
    if not is_listed and not _is_rig_file(scan.metadata):
        report.files.append(
            FileRepair(path.name, "ignored", f"{problem}; not a file of a rig bag, left alone")
        )
        return None
    start, end = _trial_records(scan.metadata)
    trial_id = (start or end or {}).get("trial_id", "")
    discarded = scan.size - scan.end_offset if not scan.complete else 0
    if not scan.messages:
        path.unlink()
        fsync_directory(path.parent)
        report.files.append(
            FileRepair(
                path.name,
                "dropped",
                f"{problem}; no complete message in it",
                chunks_damaged=scan.chunks_damaged,
                bytes_discarded=discarded,
                trial_id=trial_id,
                status="aborted",
            )
        )
        return None
    if end is None:
        status = "aborted"
    elif scan.chunks_damaged or scan.orphan_messages:
        status = "damaged"
    else:
        status = end.get("status", "ok")
    times = [m.log_time for m in scan.messages]
    entry = FileEntry(path.name, min(times), max(times) - min(times), len(scan.messages))
    counts: dict = {}
    for message in scan.messages:
        counts[message.channel_id] = counts.get(message.channel_id, 0) + 1
    repair = FileRepair(
        path.name,
        "rewritten",
        problem,
        message_count=len(scan.messages),
        chunks_damaged=scan.chunks_damaged,
        bytes_discarded=discarded,
        trial_id=trial_id,
        status=status,
    )
    report.files.append(repair)
    return _Kept(
        path,
        entry,
        [scan.channels[c] for c in sorted(scan.channels)],
        dict(scan.schemas),
        counts,
        scan.metadata,
        scan=scan,
        repair=repair,
    )


def _topics(old: BagMetadata | None, kept: list) -> list:
    topics: dict = {}
    if old is not None:
        for t in old.topics:
            topics[t.name] = TopicEntry(
                t.name,
                t.type,
                t.offered_qos_profiles,
                t.type_description_hash,
                0,
                t.serialization_format,
            )
    for item in kept:
        for channel in item.channels:
            if channel.topic not in topics:
                schema = item.schemas.get(channel.schema_id)
                topics[channel.topic] = TopicEntry(
                    name=channel.topic,
                    type=schema.name if schema is not None else "",
                    offered_qos_profiles=parse_qos_text(
                        channel.metadata.get("offered_qos_profiles", "")
                    ),
                    type_description_hash=channel.metadata.get("topic_type_hash", ""),
                    message_count=0,
                    serialization_format=channel.message_encoding,
                )
            topics[channel.topic].message_count += item.channel_counts.get(channel.id, 0)
    return list(topics.values())


def _rewrite(item: _Kept, metadata: BagMetadata) -> None:
    scan, repair, path = item.scan, item.repair, item.path
    if scan is None or scan.header is None or repair is None:
        raise BagError(f"{path}: a file to rewrite needs its scan and its repair")
    tmp = path.with_name(f".{path.name}.repair")
    start, end = _trial_records(scan.metadata)
    with atomic_file(path, tmp) as stream:
        writer = make_writer(stream, CHUNK_SIZE)
        library = scan.header.library or LIBRARY
        writer.start(
            profile=scan.header.profile or PROFILE, library=f"{library} (repaired by {LIBRARY})"
        )
        schema_ids = {}
        for sid in sorted(scan.schemas):
            schema = scan.schemas[sid]
            schema_ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids = {}
        for channel in item.channels:
            channel_ids[channel.id] = writer.register_channel(
                channel.topic,
                channel.message_encoding,
                schema_ids.get(channel.schema_id, 0),
                dict(channel.metadata),
            )
        for name, data in scan.metadata:
            if name != ROSBAG2:
                writer.add_metadata(name, data)
        for message in scan.messages:
            writer.add_message(
                channel_ids[message.channel_id],
                message.log_time,
                message.data,
                message.publish_time,
                message.sequence,
            )
        writer.flush()
        note = repair.problem
        if scan.chunks_damaged:
            note += f"; {scan.chunks_damaged} damaged chunk(s) left out"
        identity = start or end or {}
        record = end_record(
            identity.get("trial_id", ""),
            identity.get(LABEL_KEY, ""),
            identity.get("file_index", ""),
            repair.status,
            item.entry.message_count,
            item.entry.starting_time_ns,
            item.entry.starting_time_ns + item.entry.duration_ns,
            repaired="1",
            repair_note=note,
        )
        writer.add_metadata(RIG_TRIAL, {**(end or {}), **record})
        writer.add_metadata(
            ROSBAG2,
            {"serialized_metadata": metadata.serialized(), "ROS_DISTRO": metadata.ros_distro},
        )
        writer.finish()
    check = check_file(path)  # what was written must read back as sound
    verify_chunks(check)
    if check.statistics.message_count != item.entry.message_count:
        raise BagError(
            f"{path}: repair wrote {check.statistics.message_count} messages, "
            f"expected {item.entry.message_count}"
        )
