"""One atomic writer for bags' metadata, repaired bag files and the result store."""

import json
import os

import pytest

from sma_nodes.core.support.atomic import atomic_file, write_atomic, write_json


def test_a_write_that_fails_leaves_the_old_content_and_no_temporary_file(tmp_path):
    path = tmp_path / "results.json"
    write_atomic(path, b"old")
    with pytest.raises(RuntimeError), atomic_file(path) as stream:
        stream.write(b"half of the new")
        raise RuntimeError("power cut")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_the_result_store_fsyncs_the_file_and_its_directory(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(os.path.realpath(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    path = tmp_path / "trials" / "design" / "trial_0000.json"
    write_json(path, {"index": 0})
    partial = str(path.with_name(f"{path.name}.{os.getpid()}.partial"))
    assert synced == [partial, str(path.parent)]
    assert json.loads(path.read_text()) == {"index": 0}
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
