"""Fixtures shared by every test package."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def _tmpfs(path: Path, size: str) -> Iterator[bool]:
    """A tmpfs of ``size`` mounted on ``path``; yields False where mounting is not allowed."""
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        yield False
        return
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if r.returncode != 0:
        yield False
        return
    try:
        yield True
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture
def small_disk(tmp_path) -> Iterator[Callable[[str], Path]]:
    """``small_disk("6m")``: a directory on a real filesystem of that size (a tmpfs), so a
    test can fill a disk; skips where mounting needs privileges the test lacks."""
    mounts: list[contextlib.ExitStack] = []

    def make(size: str) -> Path:
        path = tmp_path / f"disk-{len(mounts)}"
        stack = contextlib.ExitStack()
        if not stack.enter_context(_tmpfs(path, size)):
            pytest.skip("mounting a small tmpfs needs root")
        mounts.append(stack)
        return path

    yield make
    for stack in reversed(mounts):
        stack.close()


@pytest.fixture
def read_only(tmp_path) -> Iterator[Callable[[Path], None]]:
    """``read_only(dir)``: make ``dir`` (and what is in it) unwritable, as a user would
    meet it. As root, permissions do not stop writes, so the directory is bind-mounted
    read-only onto itself; skips where neither works."""
    undo: list[Callable[[], None]] = []

    def make(path: Path) -> None:
        if os.geteuid() != 0:
            mode = path.stat().st_mode
            os.chmod(path, 0o555)
            undo.append(lambda: os.chmod(path, mode))
            return
        binds = [["mount", "--bind", str(path), str(path)],
                 ["mount", "-o", "remount,bind,ro", str(path)]]  # fmt: skip
        for cmd in binds:
            if subprocess.run(cmd, capture_output=True).returncode != 0:
                subprocess.run(["umount", "-l", str(path)], capture_output=True)
                pytest.skip("a read-only bind mount needs privileges the test lacks")
        undo.append(lambda: subprocess.run(["umount", "-l", str(path)], capture_output=True))

    yield make
    for u in reversed(undo):
        u()
