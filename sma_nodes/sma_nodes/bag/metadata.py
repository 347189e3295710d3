"""``metadata.yaml`` of a rosbag2 bag, version 9 (ROS 2 Jazzy), and its atomic rewrite.

The layout is what Jazzy's ``rosbag2_storage`` (``yaml.hpp``,
``convert<BagMetadata>::encode``) writes, keys in its order::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration:
        nanoseconds: <last log time - first log time>
      starting_time:
        nanoseconds_since_epoch: <first log time>
      message_count: <n>
      topics_with_message_count:
        - topic_metadata:
            name: /rig/sensors
            type: sensor_msgs/msg/JointState
            serialization_format: cdr
            offered_qos_profiles:
              - history: keep_last
                ...
            type_description_hash: RIHS01_...
          message_count: <n>
      compression_format: ""
      compression_mode: ""
      relative_file_paths:
        - <name>_0.mcap
      files:
        - path: <name>_0.mcap
          starting_time:
            nanoseconds_since_epoch: <first log time in the file>
          duration:
            nanoseconds: <n>
          message_count: <n>
      custom_data:
        rig_bag: "1"
        ...
      ros_distro: jazzy

The same mapping without the ``rosbag2_bagfile_information`` key is the
``serialized_metadata`` of the ``rosbag2`` MCAP metadata record.
``custom_data`` is a string-to-string map (rosbag2 decodes it as one).
"""

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # not POSIX: no locking
    fcntl = None  # type: ignore[assignment]

from ..core.support.atomic import write_atomic
from . import yamlfmt
from .errors import BagError, CorruptBagError, NotARigBagError

__all__ = [
    "METADATA_FILE",
    "BagMetadata",
    "DirectoryLock",
    "FileEntry",
    "TopicEntry",
    "bag_directory",
    "lock_bag",
    "read_metadata",
    "write_metadata",
]

METADATA_FILE = "metadata.yaml"
VERSION = 9
ROS_DISTRO = "jazzy"
ROOT_KEY = "rosbag2_bagfile_information"


@dataclass
class FileEntry:
    """One entry of ``files``: a closed MCAP file of the bag."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "duration": {"nanoseconds": self.duration_ns},
            "message_count": self.message_count,
        }


@dataclass
class TopicEntry:
    """One entry of ``topics_with_message_count``."""

    name: str
    type: str
    offered_qos_profiles: list
    type_description_hash: str
    message_count: int = 0
    serialization_format: str = "cdr"

    def to_dict(self) -> dict:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": self.offered_qos_profiles,
                "type_description_hash": self.type_description_hash,
            },
            "message_count": self.message_count,
        }


@dataclass
class BagMetadata:
    """The content of ``metadata.yaml``; bag-level times and counts follow from ``files``."""

    topics: list
    files: list = field(default_factory=list)
    custom_data: dict = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO
    storage_identifier: str = "mcap"
    version: int = VERSION

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def starting_time_ns(self) -> int:
        starts = [f.starting_time_ns for f in self.files if f.message_count]
        return min(starts) if starts else 0

    @property
    def duration_ns(self) -> int:
        busy = [f for f in self.files if f.message_count]
        if not busy:
            return 0
        return max(f.starting_time_ns + f.duration_ns for f in busy) - self.starting_time_ns

    def to_dict(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [t.to_dict() for t in self.topics],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in self.files],
            "files": [f.to_dict() for f in self.files],
            "custom_data": dict(sorted(self.custom_data.items())) or None,
            "ros_distro": self.ros_distro,
        }

    def serialized(self) -> str:
        """``serialized_metadata`` of the MCAP ``rosbag2`` record (yaml-cpp ``Dump`` of the node)."""
        return yamlfmt.dump(self.to_dict())

    def to_yaml(self) -> str:
        """The text of ``metadata.yaml``."""
        return yamlfmt.dump({ROOT_KEY: self.to_dict()}) + "\n"

    @classmethod
    def from_dict(cls, info: Any, where: str) -> "BagMetadata":
        """Parse a ``rosbag2_bagfile_information`` mapping; :class:`CorruptBagError` names ``where``."""

        def fail(problem: str):
            raise CorruptBagError(f"{where}: {problem}")

        if not isinstance(info, dict):
            fail("rosbag2_bagfile_information is not a mapping")
        for key in (
            "version",
            "storage_identifier",
            "relative_file_paths",
            "topics_with_message_count",
            "files",
        ):
            if key not in info:
                fail(f"has no '{key}'")
        version = info["version"]
        if not isinstance(version, int) or not 1 <= version <= VERSION:
            fail(f"version {version!r} is not a rosbag2 metadata version up to {VERSION}")
        if info["storage_identifier"] != "mcap":
            fail(f"storage_identifier is {info['storage_identifier']!r}, not 'mcap'")
        if info.get("compression_format") or info.get("compression_mode"):
            fail("compressed bags are not supported (compression_format/compression_mode set)")
        topics = []
        for i, item in enumerate(info["topics_with_message_count"] or []):
            try:
                meta = item["topic_metadata"]
                qos = meta.get("offered_qos_profiles", [])
                if isinstance(qos, str):  # version <= 8: a YAML string
                    qos = (yamlfmt.load(qos) or []) if qos.strip() else []
                if not isinstance(qos, list) or not all(isinstance(q, dict) for q in qos):
                    fail(
                        f"topic {meta.get('name')!r}: offered_qos_profiles is not a list of mappings"
                    )
                topics.append(
                    TopicEntry(
                        name=str(meta["name"]),
                        type=str(meta["type"]),
                        offered_qos_profiles=qos,
                        type_description_hash=str(meta.get("type_description_hash", "")),
                        message_count=int(item["message_count"]),
                        serialization_format=str(meta["serialization_format"]),
                    )
                )
            except (KeyError, TypeError, ValueError, AttributeError):
                fail(f"topics_with_message_count[{i}] is not a topic entry")
        paths = info["relative_file_paths"] or []
        if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
            fail("relative_file_paths is not a list of file names")
        files = []
        for i, item in enumerate(info["files"] or []):
            try:
                files.append(
                    FileEntry(
                        path=str(item["path"]),
                        starting_time_ns=int(item["starting_time"]["nanoseconds_since_epoch"]),
                        duration_ns=int(item["duration"]["nanoseconds"]),
                        message_count=int(item["message_count"]),
                    )
                )
            except (KeyError, TypeError, ValueError):
                fail(
                    f"files[{i}] is not a file entry (path, starting_time, duration, message_count)"
                )
        if [f.path for f in files] != paths:
            fail("files and relative_file_paths do not list the same files")
        custom = info.get("custom_data") or {}
        if not isinstance(custom, dict):
            fail("custom_data is not a mapping")
        return cls(
            topics=topics,
            files=files,
            custom_data={str(k): "" if v is None else str(v) for k, v in custom.items()},
            ros_distro=str(info.get("ros_distro") or ""),
            storage_identifier="mcap",
            version=version,
        )


def bag_directory(directory: str | os.PathLike) -> Path:
    """``directory`` as a Path, if it is a directory; :class:`NotARigBagError` if not."""
    directory = Path(directory)
    if not directory.is_dir():
        raise NotARigBagError(f"{directory}: no such bag directory")
    return directory


def read_metadata(directory: Path) -> BagMetadata:
    """Read ``DIR/metadata.yaml``.

    Raises :class:`NotARigBagError` when ``directory`` is not a bag directory or
    the file is no rosbag2 metadata, :class:`CorruptBagError` when it cannot be
    parsed or misses a field.
    """
    directory = bag_directory(directory)
    path = directory / METADATA_FILE
    if not path.is_file():
        raise NotARigBagError(f"{directory} is not a bag: it has no {METADATA_FILE}")
    try:
        document = yamlfmt.load(path.read_text(encoding="utf-8"))
    except (yamlfmt.yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CorruptBagError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(document, dict) or ROOT_KEY not in document:
        raise NotARigBagError(f"{path} is not rosbag2 metadata: no '{ROOT_KEY}' key")
    return BagMetadata.from_dict(document[ROOT_KEY], str(path))


class DirectoryLock:
    """An exclusive ``flock`` on the bag directory itself, held by a writer for its lifetime.

    It keeps :func:`~sma_nodes.bag.repair.repair_bag` off a bag that is being
    recorded. The kernel drops it when the process dies, SIGKILL included, so
    it never needs cleaning up and leaves no file behind.
    """

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self._fd: int | None = None

    def acquire(self, blocking: bool = False) -> bool:
        if fcntl is None or self._fd is not None:
            return True
        fd = os.open(self.directory, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except OSError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the lock
            self._fd = None

    def __del__(self) -> None:
        self.release()


def lock_bag(directory: Path, refusal: str) -> DirectoryLock:
    """The :class:`DirectoryLock` of a bag directory, taken; :class:`BagError` ``refusal`` when
    another process holds it."""
    lock = DirectoryLock(directory)
    if not lock.acquire():
        raise BagError(refusal)
    return lock


def write_metadata(directory: Path, metadata: BagMetadata) -> None:
    """Atomically (re)write ``DIR/metadata.yaml``."""
    write_atomic(Path(directory) / METADATA_FILE, metadata.to_yaml().encode("utf-8"))
