"""Replacing a file atomically: a reader, or a crash, sees the old text or the new, never a
part of either.

Used for the files that are rewritten in place: the session index (``trials.csv``,
``session.yaml``) and the prediction cache.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def atomic_write_text(path: Path | str, text: str) -> None:
    """Write ``text`` (UTF-8, line endings as given) to ``path``, replacing it atomically.

    The text goes to a temporary file in the same directory (a rename is atomic only
    within one filesystem), which is flushed and fsynced, then renamed over ``path``; the
    directory is fsynced last, so that the rename itself survives a power cut. On any
    failure (an OSError, a KeyboardInterrupt) the temporary file is removed, ``path`` is
    left as it was, and the exception propagates.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    # the new file is in place; a filesystem that cannot fsync a directory keeps it so
    with contextlib.suppress(OSError):
        _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    dfd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


__all__ = ["atomic_write_text"]
