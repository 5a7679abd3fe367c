"""rig.atomic: a file replaced whole or not at all, and no temporary file left behind."""

from __future__ import annotations

import os
import stat
import threading

import pytest

import rig.atomic as atomic
from rig.atomic import atomic_write_text

OLD = "trial,outcome\r\n1,success\r\n"


@pytest.fixture
def old_file(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_bytes(OLD.encode())
    return path


def test_the_text_replaces_the_file_byte_for_byte(old_file):
    new = "trial,outcome\r\n1,success\r\n2,fall\r\nm_c \u2264 1 kg\n"
    atomic_write_text(old_file, new)
    assert old_file.read_bytes() == new.encode("utf-8")  # UTF-8, line endings kept
    assert os.listdir(old_file.parent) == ["trials.csv"]
    fresh = old_file.parent / "new.json"
    atomic_write_text(str(fresh), "{}\n")  # a str path, a file that did not exist
    assert fresh.read_text() == "{}\n"


@pytest.mark.parametrize(
    "failing, error",
    [
        ("write", UnicodeEncodeError),  # text UTF-8 cannot carry: fails inside the write
        ("fsync", OSError(28, "No space left on device")),
        ("fsync", KeyboardInterrupt()),
        ("replace", OSError(18, "Invalid cross-device link")),
        ("replace", KeyboardInterrupt()),
    ],
)
def test_a_failed_write_leaves_the_old_file_and_no_temporary_file(
    old_file, monkeypatch, failing, error
):
    text = "trial,outcome\r\n"
    if failing == "write":
        text += "\udcff"  # a lone surrogate
    else:

        def fail(*args, **kwargs):
            raise error

        monkeypatch.setattr(atomic.os, failing, fail)
    with pytest.raises(error if isinstance(error, type) else type(error)):
        atomic_write_text(old_file, text)
    monkeypatch.undo()
    assert old_file.read_bytes() == OLD.encode()
    assert os.listdir(old_file.parent) == ["trials.csv"]


def test_a_missing_directory_fails_and_creates_nothing(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "gone" / "x.csv", "x")
    assert os.listdir(tmp_path) == []


def test_the_data_is_synced_before_the_rename_and_the_directory_after(old_file, monkeypatch):
    calls: list[tuple[str, object]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        kind = "dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file"
        calls.append(("fsync", kind))
        real_fsync(fd)

    def replace(src, dst):
        calls.append(("replace", (os.path.dirname(src), os.fspath(dst))))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    atomic_write_text(old_file, "new\n")
    # the temporary file is beside the target: a rename within one filesystem
    assert calls == [
        ("fsync", "file"),
        ("replace", (str(old_file.parent), str(old_file))),
        ("fsync", "dir"),
    ]


def test_a_reader_sees_the_old_text_or_the_new_never_a_part(tmp_path):
    """Rewritten 50 times under a reader that never stops reading: every read is one of
    the two whole texts (an in-place rewrite shows the reader an empty or a cut file)."""
    path = tmp_path / "big.csv"
    texts = ["a" * 300_000 + "\n", "b" * 200_000 + "\n"]
    atomic_write_text(path, texts[0])
    done = threading.Event()
    seen: list[str] = []
    bad: list[int] = []

    def read() -> None:
        while not done.is_set():
            got = path.read_text()
            seen.append(got[:1])
            if got not in texts:
                bad.append(len(got))

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for i in range(50):
            atomic_write_text(path, texts[i % 2])
    finally:
        done.set()
        reader.join()
    assert not bad, f"{len(bad)} partial reads, e.g. {bad[:5]} characters"
    assert len(seen) > 1
    assert os.listdir(tmp_path) == ["big.csv"]
