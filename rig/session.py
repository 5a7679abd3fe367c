"""A session on disk: its layout, its index files (session.yaml, trials.csv), its lock.

The trials' own files are ``rig.trialfile``'s.

::

    logs/<session-id>/            e.g. logs/20261213-142501-demo/
      session.yaml                resolved protocol, software version, backend, seed
      trials.csv                  one row per finished trial (rewritten atomically)
      trials/0001.mcap            trial 1, first attempt
      trials/0001-2.mcap          trial 1, second attempt (the first was aborted)

Both index files are replaced atomically (temporary file, fsync, ``os.replace``), so a
crash leaves either the old or the new version, never a torn one. A trial is "finished"
when its row is in trials.csv; an MCAP without a row is from a run killed mid-trial (it
is still readable: ``read_trial`` recovers its complete chunks).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import os
import re
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from rig.atomic import atomic_write_text
from rig.errors import EXIT_USAGE, RigError
from rig.records import (
    OUTCOMES,
    TrialInfo,
    TrialLog,
    TrialResult,
)

SESSION_FILE = "session.yaml"
TRIALS_FILE = "trials.csv"
TRIALS_DIR = "trials"

#: trials.csv columns, in order: the fixed ones first, then the extras.
COLUMNS: tuple[str, ...] = (
    "trial",
    "condition",
    "m_c_kg",
    "l_6_m",
    "theta_c_rad",
    "repetition",
    "outcome",
    "reason",
    "steps",
    "distance_m",
    "duration_s",
    "mean_speed_m_s",
    "mean_stride_m",
    "mcap",
    "attempt",
    "condition_label",
    "seed",
    "detail",
    "t_start_s",
)
_FIXED = 14
"""The first columns, whose names and order are fixed; the extras may be absent."""


class SessionError(RigError):
    """A session on disk is missing, unreadable or busy; one line saying what to do."""

    exit_status = EXIT_USAGE


# --- layout -------------------------------------------------------------------------------


def session_id(name: str, when: float | None = None, max_slug: int = 60) -> str:
    """``20261213-142501-demo``: local time, then the name made path-safe (ASCII letters,
    digits, ``_.-``) and cut to ``max_slug`` characters, so that the directory's name stays
    far below every file system's 255 bytes, whatever the name."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when))
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.")
    slug = slug[:max_slug].rstrip("-.")
    return f"{stamp}-{slug}" if slug else stamp


def new_session_dir(out_dir: Path, name: str) -> Path:
    """Create ``out_dir/<session-id>``; ``-2``, ``-3``... when that id is already taken
    (two sessions in the same second), so the directory is always new. SessionError (one
    line) if it cannot be created."""
    out_dir = Path(out_dir)
    base = session_id(name)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for n in range(1, 10_000):
            path = out_dir / (base if n == 1 else f"{base}-{n}")
            try:
                path.mkdir()
            except FileExistsError:
                continue
            (path / TRIALS_DIR).mkdir()
            return path
    except OSError as e:
        raise SessionError(
            f"cannot create a session directory in {out_dir}: {e.strerror or e}"
        ) from None
    raise SessionError(f"cannot create a session directory in {out_dir}: all ids taken")


def trial_relpath(trial: int, attempt: int = 1) -> str:
    """``trials/0001.mcap`` for a first attempt, ``trials/0001-2.mcap`` for the second."""
    stem = f"{trial:04d}" if attempt == 1 else f"{trial:04d}-{attempt}"
    return f"{TRIALS_DIR}/{stem}.mcap"


# --- trials.csv rows ----------------------------------------------------------------------


@dataclass(frozen=True)
class TrialRow:
    """One row of trials.csv, typed."""

    trial: int
    condition: int
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    repetition: int
    outcome: str
    reason: str
    steps: int
    distance_m: float
    duration_s: float
    mean_speed_m_s: float
    mean_stride_m: float
    mcap: str
    """The trial's MCAP file, relative to the session directory."""
    attempt: int = 1
    condition_label: str = ""
    seed: int = 0
    detail: str = ""
    t_start_s: float = 0.0
    """The trial's start on the session clock (s since the session started)."""

    @classmethod
    def of(cls, info: TrialInfo, result: TrialResult, mcap_relpath: str) -> TrialRow:
        return cls(
            trial=info.trial,
            condition=info.condition,
            m_c_kg=info.m_c_kg,
            l_6_m=info.l_6_m,
            theta_c_rad=info.theta_c_rad,
            repetition=info.repetition,
            outcome=result.outcome,
            reason=result.reason,
            steps=result.steps,
            distance_m=result.distance_m,
            duration_s=result.duration_s,
            mean_speed_m_s=result.mean_speed_m_s,
            mean_stride_m=result.mean_stride_m,
            mcap=mcap_relpath,
            attempt=info.attempt,
            condition_label=info.condition_label,
            seed=info.seed,
            detail=result.detail,
            t_start_s=result.t_start_s,
        )

    def to_csv(self) -> dict[str, str]:
        return {c: _csv_text(getattr(self, c)) for c in COLUMNS}

    @classmethod
    def from_csv(cls, row: dict[str, str]) -> TrialRow:
        """Raises ValueError naming the bad column."""
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            text = row.get(f.name)
            if text is None:
                if f.default is dataclasses.MISSING:
                    raise ValueError(f"column {f.name} is missing")
                continue
            conv = _ROW_TYPES[f.name]
            try:
                kwargs[f.name] = conv(text) if conv is not str else text
            except ValueError:
                raise ValueError(f"bad {f.name} {text!r}") from None
        if kwargs["outcome"] not in OUTCOMES:
            raise ValueError(
                f"unknown outcome {kwargs['outcome']!r} (one of {', '.join(OUTCOMES)})"
            )
        return cls(**kwargs)


_ROW_TYPES: dict[str, type] = get_type_hints(TrialRow)


def _csv_text(v: Any) -> str:
    return repr(v) if isinstance(v, float) else str(v)  # repr: floats read back exactly


def _write_rows(path: Path, rows: list[TrialRow]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow(row.to_csv())
    atomic_write_text(path, buf.getvalue())


def read_trials_csv(path: Path) -> list[TrialRow]:
    """trials.csv as typed rows; SessionError if it is missing or malformed."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SessionError(
            f"{path}: no trials.csv; not a session directory, or it was never started"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SessionError(
            f"{path}: cannot read trials.csv ({e}); restore it from a backup"
        ) from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    header = tuple(reader.fieldnames or ())
    if header[:_FIXED] != COLUMNS[:_FIXED]:
        raise SessionError(
            f"{path}: unexpected header {','.join(header) or '(empty)'}; "
            f"expected {','.join(COLUMNS)}"
        )
    rows = []
    for rec in reader:
        try:
            if None in rec or None in rec.values():
                raise ValueError(f"wrong number of fields ({len(header)} expected)")
            rows.append(TrialRow.from_csv(rec))
        except (ValueError, TypeError) as e:
            raise SessionError(
                f"{path} line {reader.line_num}: {e}; fix or delete that row"
            ) from None
    return rows


# --- writing a session --------------------------------------------------------------------


LOCK_FILE = ".lock"


class SessionLockedError(SessionError):
    """Another process is writing the session."""


class SessionLock:
    """One writer per session directory: an advisory ``flock`` on ``DIR/.lock``.

    The file names its holder (pid, host, since when) for the message a second writer
    gets. The kernel drops the lock when its holder dies, however it dies, so a lock
    file left with a holder in it is stale and is taken over (``stale`` says whose it
    was). Readers (``rig report``) never take it."""

    def __init__(self, dir: Path) -> None:
        self.path = Path(dir) / LOCK_FILE
        self.stale: str | None = None
        """The holder named in a lock file left behind by a process that died."""
        self._fd: int | None = None

    def acquire(self) -> SessionLock:
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise SessionError(
                f"{self.path.parent}: cannot lock the session ({e.strerror}); "
                "it must be writable to run or resume"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 200).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise SessionLockedError(
                f"{self.path.parent} is being written by {holder}: wait for that run to end "
                "(or stop it), then resume"
            ) from None
        previous = os.read(fd, 200).decode(errors="replace").strip()
        self.stale = previous or None
        since = time.strftime("%Y-%m-%d %H:%M:%S")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {since}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Unlock, leaving an empty lock file (a holder named in it would read as stale)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, 0)
        os.close(self._fd)  # closing the descriptor drops the flock
        self._fd = None

    __del__ = release  # a writer dropped without close (a test, a crash path) lets go


class SessionWriter:
    """Owns one session directory's index files while a session runs (or resumes), as
    its one writer (``SessionLock``); ``close`` lets go."""

    def __init__(self, dir: Path, *, lock: bool = True):
        """Opens ``dir`` (creating it and an empty trials.csv if needed). On resume the
        existing trials.csv is kept and must be readable. SessionLockedError if another
        process writes it; ``stale_lock`` names a dead previous writer."""
        self.dir = Path(dir)
        try:
            (self.dir / TRIALS_DIR).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SessionError(
                f"{self.dir}: cannot create the session ({e.strerror}); choose another --out"
            ) from None
        self._lock = SessionLock(self.dir).acquire() if lock else None
        self.stale_lock = self._lock.stale if self._lock else None
        self._csv = self.dir / TRIALS_FILE
        try:
            if self._csv.exists():
                self._rows = read_trials_csv(self._csv)
            else:
                self._rows = []
                _write_rows(self._csv, [])
        except OSError as e:
            self.close()
            raise SessionError(
                f"{self._csv}: cannot write ({e.strerror}); the session must be writable"
            ) from None
        except BaseException:
            self.close()
            raise

    @property
    def rows(self) -> list[TrialRow]:
        return list(self._rows)

    def write_session(self, meta: dict[str, Any]) -> None:
        """session.yaml (resolved protocol, software, backend, seed...), atomically."""
        text = yaml.safe_dump(meta, sort_keys=False, allow_unicode=True)
        atomic_write_text(self.dir / SESSION_FILE, text)

    def trial_path(self, trial: int, attempt: int = 1) -> Path:
        """Where a trial's MCAP goes (see ``trial_relpath``)."""
        return self.dir / trial_relpath(trial, attempt)

    def prepare_trial_path(self, trial: int, attempt: int = 1) -> Path:
        """``trial_path``, made free to record into: a file already there that has no row
        in trials.csv (a run killed mid-trial) is renamed ``0001.killed.mcap`` (then
        ``.killed-2`` ...) rather than overwritten. A finished trial's file is an error."""
        path = self.trial_path(trial, attempt)
        rel = trial_relpath(trial, attempt)
        if any(r.mcap == rel for r in self._rows):
            raise SessionError(
                f"{path}: trial {trial} attempt {attempt} is already finished; "
                "record the next attempt instead"
            )
        if path.exists():
            stem = path.name.removesuffix(".mcap")
            for n in range(1, 1000):
                aside = path.with_name(f"{stem}.killed{'' if n == 1 else f'-{n}'}.mcap")
                if not aside.exists():
                    os.replace(path, aside)
                    break
        return path

    def close(self) -> None:
        if self._lock is not None:
            self._lock.release()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def append_trial(self, info: TrialInfo, result: TrialResult, mcap_relpath: str) -> TrialRow:
        """Add the trial's row: trials.csv is rewritten whole, atomically, so a failed
        write leaves the previous file as it was."""
        row = TrialRow.of(info, result, mcap_relpath)
        _write_rows(self._csv, [*self._rows, row])
        self._rows.append(row)
        return row


# --- the resume rule ----------------------------------------------------------------------


@dataclass(frozen=True)
class Todo:
    """A planned trial still to run, and how."""

    planned: Any
    """The ``rig.plan.PlannedTrial``."""
    attempt: int
    """The next attempt's number (1 for a trial never run)."""
    rig_aborts: int
    """Its attempts so far that the rig aborted (the operator's stops do not count)."""


def remaining(rows: list[TrialRow], plan: list[Any], retry_aborted: int) -> list[Todo]:
    """What a session (or its resume) still has to run, in plan order: every planned trial
    that has neither an attempt that walked (success or fall) nor used up its retries
    (more than ``retry_aborted`` rig-fault aborts)."""
    by_trial: dict[int, list[TrialRow]] = {}
    for r in rows:
        by_trial.setdefault(r.trial, []).append(r)
    todo = []
    for p in plan:
        done = by_trial.get(p.trial, [])
        rig_aborts = sum(1 for r in done if r.outcome == "abort" and r.reason != "operator")
        walked = any(r.outcome != "abort" for r in done)
        if not walked and rig_aborts <= retry_aborted:
            attempt = 1 + max((r.attempt for r in done), default=0)
            todo.append(Todo(p, attempt, rig_aborts))
    return todo


# --- reading a session --------------------------------------------------------------------


@dataclass
class Session:
    """A session read back: its metadata and typed trial rows."""

    dir: Path
    meta: dict[str, Any]
    trials: list[TrialRow]

    def mcap_path(self, row: TrialRow) -> Path:
        return self.dir / row.mcap

    def read(self, row: TrialRow) -> TrialLog:
        """The trial behind one row."""
        from rig.trialfile import read_trial

        return read_trial(self.mcap_path(row))


def load_session(dir: Path) -> Session:
    """Read session.yaml and trials.csv; SessionError (one line) if either is unusable."""
    dir = Path(dir)
    if not dir.is_dir():
        raise SessionError(
            f"{dir}: no such session directory; check the path (sessions are in logs/)"
        )
    meta_path = dir / SESSION_FILE
    try:
        meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SessionError(f"{meta_path}: missing; not a session directory") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise SessionError(f"{meta_path}: unreadable ({first}); restore it or rerun") from None
    if meta is None:
        meta = {}
    if not isinstance(meta, dict):
        raise SessionError(f"{meta_path}: not a mapping; restore it or rerun")
    return Session(dir=dir, meta=meta, trials=read_trials_csv(dir / TRIALS_FILE))


__all__ = [
    "COLUMNS",
    "Session",
    "SessionError",
    "SessionLock",
    "SessionLockedError",
    "SessionWriter",
    "TrialRow",
    "load_session",
    "new_session_dir",
    "read_trials_csv",
    "session_id",
    "trial_relpath",
]
