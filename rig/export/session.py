"""A session exported: every table of ``rig.export.tables`` into one folder, trial by trial.

Which trials: the rows of trials.csv (finished trial attempts), in its order; a trial file
left by a killed run (``0004.killed.mcap``, no row) is not a finished trial and is left
out. A trial's walker parameters are its file's (the "walker" metadata), else its
condition's from session.yaml's protocol. A trial whose MCAP is missing, unreadable or
unfinished keeps its ``trials`` row, as in the report's trials.csv (``mcap_data`` says
which, the descriptors are empty), and adds no rows to the other tables; each such trial
is a warning. The export fails (ExportError, no file written) when the session has no
finished trial, or when no trial's file could be read: an export with no step, state or
event at all is not what anyone asked for.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.errors import EXIT_FAILURE, EXIT_USAGE, RigError
from rig.export.tables import (
    RECORD_TABLES,
    TABLES,
    TRIALS,
    trial_record,
    trial_tables,
    trials_table,
)
from rig.export.writers import FORMATS, TableWriter, open_writer
from rig.records import TrialLog
from rig.report.descriptors import TrialDescriptors, describe
from rig.session import Session, SessionError, TrialRow, load_session
from rig.trialfile import TrialFileError

DEFAULT_DIR = "export"
"""The export's folder inside the session directory, beside ``report/``."""


class ExportError(RigError):
    """The export cannot be made; one line saying why and what to do."""


@dataclass(frozen=True)
class TrialRead:
    """One trials.csv row with what its file gave: the log (None if it gave nothing usable),
    the report's descriptors, and what was wrong with the file ('' if nothing)."""

    row: TrialRow
    log: TrialLog | None
    desc: TrialDescriptors
    problem: str = ""

    @property
    def warning(self) -> str:
        """One line for the user ('' if none)."""
        if not self.problem:
            return ""
        r = self.row
        where = f"trial {r.trial}" + (f" attempt {r.attempt}" if r.attempt > 1 else "")
        return f"{where}: {self.problem}; its row is exported without steps, strikes or states"


def read_row(session: Session, row: TrialRow) -> TrialRead:
    """A row's trial file, classified as the report classifies it
    (``rig.report.descriptors.read_descriptors``), so both write the same descriptors."""
    if not session.mcap_path(row).is_file():
        return TrialRead(row, None, TrialDescriptors(data="missing"), f"{row.mcap} is missing")
    try:
        log = session.read(row)
    except TrialFileError as e:
        return TrialRead(row, None, TrialDescriptors(data="unreadable"), str(e))
    if log.result is None:
        why = f"{row.mcap} is unfinished (no result record)"
        return TrialRead(row, log, TrialDescriptors(data="unfinished"), why)
    return TrialRead(row, log, describe(log))


@dataclass
class ExportResult:
    """What an export wrote."""

    out: Path
    format: str
    files: dict[str, Path] = field(default_factory=dict)
    """Table name -> its file."""
    rows: dict[str, int] = field(default_factory=dict)
    """Table name -> its row count."""
    warnings: list[str] = field(default_factory=list)
    trials_read: int = 0
    """Trials whose records were exported (the others have only their ``trials`` row)."""
    seconds: float = 0.0


def condition_walkers(session: Session) -> dict[int, Any]:
    """Each condition's walker (``WalkerParams``) from session.yaml's protocol, for the
    trials whose file recorded none; {} when the protocol cannot be read."""
    from rig.protocol import protocol_from_resolved

    try:
        protocol = protocol_from_resolved(session.meta["protocol"])
        return {c.index: protocol.params_for(c) for c in protocol.conditions}
    except Exception:  # noqa: BLE001 (no protocol, or not this version's: the columns stay null)
        return {}


def _reads(session: Session) -> Iterator[TrialRead]:
    for row in session.trials:
        yield read_row(session, row)


def export_session(
    session_dir: Path,
    fmt: str = "parquet",
    out: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ExportResult:
    """Write every table of the session in ``session_dir`` as ``fmt`` into ``out``
    (default SESSION/export/). ``progress(done, total)`` is called after each trial.
    SessionError for a directory that is not a session, ExportError when there is
    nothing to export (see the module docstring)."""
    t0 = time.perf_counter()
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}: use {' or '.join(FORMATS)}", EXIT_USAGE)
    session = load_session(Path(session_dir))
    out = Path(out) if out is not None else session.dir / DEFAULT_DIR
    total = len(session.trials)
    if total == 0:
        raise ExportError(
            f"{session.dir}: no finished trial in trials.csv; nothing to export "
            "(run or resume the session first)",
            EXIT_USAGE,
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ExportError(f"cannot create {out}: {e.strerror}; choose another -o DIR") from None
    result = ExportResult(out=out, format=fmt)
    writers: dict[str, TableWriter] = {}
    try:
        for spec in TABLES:
            writers[spec.name] = open_writer(fmt, out, spec.name, spec.schema)
        records, problems = [], []
        walkers = condition_walkers(session)
        for done, read in enumerate(_reads(session), start=1):
            params = read.log.params if read.log is not None else None
            if params is None:
                params = walkers.get(read.row.condition)
            records.append(trial_record(read.row, read.desc, params))
            if read.problem:
                result.warnings.append(read.warning)
                problems.append(read.problem)
            if read.desc.data == "ok" and read.log is not None:
                result.trials_read += 1
                for name, table in trial_tables(read.log, read.row).items():
                    writers[name].write(table)
                    result.rows[name] = result.rows.get(name, 0) + table.num_rows
            if progress is not None:
                progress(done, total)
        if result.trials_read == 0:
            raise ExportError(
                f"{session.dir}: none of the {total} trial files could be read (first: "
                f"{problems[0]}); nothing exported: check the trials/ folder",
                EXIT_FAILURE,
            )
        writers[TRIALS.name].write(trials_table(records))
        result.rows = {TRIALS.name: len(records)} | {
            name: result.rows.get(name, 0) for name in RECORD_TABLES
        }
        for name, w in writers.items():
            w.commit()
            result.files[name] = w.path
    except OSError as e:
        for w in writers.values():
            w.discard()
        raise ExportError(f"cannot write {out}: {e.strerror or e}; choose another -o DIR") from None
    except BaseException:
        for w in writers.values():
            w.discard()
        raise
    result.seconds = time.perf_counter() - t0
    return result


__all__ = [
    "DEFAULT_DIR",
    "ExportError",
    "ExportResult",
    "RECORD_TABLES",
    "SessionError",
    "export_session",
    "read_row",
]
