"""Files replaced all at once: a reader finds the old content or the new one, never a part.

The new content goes to a temporary file beside the target, is fsynced,
renamed over the target, and the directory is fsynced: after a crash or a
power cut a file that exists is complete, which is what resuming a campaign
and reading a bag back rely on.
"""

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_file", "write_atomic", "write_json", "fsync_directory"]


def fsync_directory(directory: Path) -> None:
    """Make a rename or unlink in ``directory`` durable (where the file system allows it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_file(path: Path, temporary: Path | None = None) -> Iterator[BinaryIO]:
    """A binary stream whose content replaces ``path`` when the block ends without an error.

    Parameters
    ----------
    path : path
        The file to replace; its directory must exist.
    temporary : path, optional
        Where the content is written first (default ``.<name>.tmp`` beside
        ``path``); it is removed if the block raises.
    """
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp") if temporary is None else Path(temporary)
    try:
        with open(temporary, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    os.replace(temporary, path)
    fsync_directory(path.parent)


def write_atomic(path: Path, data: bytes, temporary: Path | None = None) -> None:
    """Replace ``path`` by ``data`` all at once (see :func:`atomic_file`)."""
    with atomic_file(path, temporary) as stream:
        stream.write(data)


def write_json(path: Path, document: object) -> None:
    """Write ``document`` atomically (:func:`write_atomic`): a file that
    exists is complete, also after a power cut, which resuming a campaign relies on."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # one partial file per writer: a mirror may share the directory with the identifier's store
    write_atomic(
        path,
        json.dumps(document, indent=1, allow_nan=False).encode("utf-8"),
        path.with_name(f"{path.name}.{os.getpid()}.partial"),
    )
