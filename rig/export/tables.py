"""The export's tables: their schemas, and one trial's rows as pyarrow Tables.

Tidy tables, one observation per row, joined on ``(trial, attempt)``:

``trials``        one row per trials.csv row (a finished trial attempt): the session's
                  columns, the report's per-trial descriptors (the same values as the
                  report's trials.csv), then the trial's walker parameters from its MCAP
``steps``         one row per ``/trial/step`` record
``heel_strikes``  one row per ``/walker/heel_strike`` record
``states``        the time series: one row per ``/walker/state`` sample
``commands``      one row per ``/walker/command`` sent
``events``        one row per ``/trial/event`` (arm, launch, the outcome and its reason)

The per-trial tables are long: all trials in one table, keyed by ``trial`` and
``attempt`` (and ``condition``, to group without a join), one trial after the other in
trials.csv's order. One file per table rather than per trial, because the questions asked
of a session cut across trials (every trial's periods of a condition, all states at the
heel strikes) and pandas and polars filter one file by column faster than they open 40;
the Parquet writer puts each trial in its own row group, so reading one trial back reads
only its part of the file.

Columns are the record fields of ``rig.records`` under their own names (``l1_m``,
``theta1_dot_rad_s``, ``t_trial_s``: the unit is the name's suffix, ``sim_model.units``),
the same names as in the MCAP's JSON schemas and ``trial_arrays``, so one vocabulary runs
from the file to the notebook; each Parquet field carries its unit in its metadata. The
raw CAN frames (``/can/frames``) are left out: they are the link's record, not the walk's,
and ``read_trial`` gives them back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, get_type_hints

import pyarrow as pa

from rig.records import CommandSample, HeelStrikeRecord, StateSample, Step, TrialEvent, TrialLog
from rig.report.csvfiles import TRIAL_EXTRAS
from rig.report.descriptors import TrialDescriptors
from rig.session import TrialRow
from sim_model.params import FIELDS as WALKER_FIELDS
from sim_model.units import unit_of

KEY: tuple[str, ...] = ("trial", "attempt", "condition")
"""The columns that open every per-trial table: which trial attempt a row is of."""


@dataclass(frozen=True)
class Column:
    """One column of an exported table."""

    name: str
    type: pa.DataType
    doc: str = ""

    def field(self) -> pa.Field:
        meta = {"unit": unit_of(self.name)} if unit_of(self.name) else {}
        if self.doc:
            meta["description"] = self.doc
        return pa.field(self.name, self.type, metadata=meta or None)


@dataclass(frozen=True)
class TableSpec:
    """An exported table: its file stem and its columns, in order."""

    name: str
    columns: tuple[Column, ...]
    doc: str = ""

    @property
    def schema(self) -> pa.Schema:
        return pa.schema([c.field() for c in self.columns], metadata={"description": self.doc})

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)


def _arrow_type(tp: Any) -> pa.DataType:
    """bool, int, float as themselves; str, and a Literal of strings, as text."""
    return {bool: pa.bool_(), int: pa.int64(), float: pa.float64()}.get(tp, pa.string())


def _record_columns(cls: type) -> tuple[Column, ...]:
    """A record dataclass's fields as columns, in order (bytes left out: raw frames)."""
    hints = get_type_hints(cls)
    return tuple(
        Column(f.name, _arrow_type(hints[f.name]))
        for f in dataclasses.fields(cls)
        if hints[f.name] is not bytes
    )


_KEY_COLUMNS = (
    Column("trial", pa.int64(), "1-based index in the session's plan"),
    Column("attempt", pa.int64(), "1, or >1 for a repeat of an aborted trial"),
    Column("condition", pa.int64(), "1-based condition index"),
)


def _record_spec(name: str, cls: type, doc: str) -> TableSpec:
    return TableSpec(name, _KEY_COLUMNS + _record_columns(cls), doc)


#: Record tables, each with the TrialLog attribute it is made from.
RECORD_TABLES: dict[str, tuple[TableSpec, str]] = {
    "steps": (_record_spec("steps", Step, "one row per step (/trial/step)"), "steps"),
    "heel_strikes": (
        _record_spec("heel_strikes", HeelStrikeRecord, "one row per accepted heel strike"),
        "heel_strikes",
    ),
    "states": (
        _record_spec("states", StateSample, "the measured time series (/walker/state)"),
        "states",
    ),
    "commands": (
        _record_spec("commands", CommandSample, "every HOST_CMD sent (/walker/command)"),
        "commands",
    ),
    "events": (_record_spec("events", TrialEvent, "arm, launch, outcome..."), "events"),
}

_DESCRIPTOR_DOCS = {
    "n_steps_logged": "/trial/step records in the MCAP",
    "energy_per_step_j": "mean net actuator work per covered step",
    "mcap_data": "ok, missing, unfinished or unreadable",
}


def _descriptor_fields() -> dict[str, str]:
    """The report's trials.csv extras (``rig.report.csvfiles.TRIAL_EXTRAS``) -> their
    ``TrialDescriptors`` attribute, in the report's order, so the export follows the report
    (``mcap_data`` is ``data``; a column without an attribute of its name is left out)."""
    names = {f.name for f in dataclasses.fields(TrialDescriptors)}
    out = {}
    for column in TRIAL_EXTRAS:
        attr = "data" if column == "mcap_data" else column
        if attr in names:
            out[column] = attr
    return out


#: Column -> its ``TrialDescriptors`` attribute.
_DESCRIPTOR_FIELDS = _descriptor_fields()
_DESCRIPTOR_HINTS = get_type_hints(TrialDescriptors)
#: The report's per-trial descriptors, as its trials.csv names them.
DESCRIPTOR_COLUMNS: tuple[Column, ...] = tuple(
    Column(c, _arrow_type(_DESCRIPTOR_HINTS[a]), _DESCRIPTOR_DOCS.get(c, ""))
    for c, a in _DESCRIPTOR_FIELDS.items()
)

_ROW_COLUMNS = _record_columns(TrialRow)
#: The trial's walker parameters (``WalkerParams``' fields), except those trials.csv has.
PARAM_COLUMNS: tuple[Column, ...] = tuple(
    Column(name, pa.string() if f.type == "str" else pa.float64(), "the trial's walker")
    for name, f in WALKER_FIELDS.items()
    if name not in {c.name for c in _ROW_COLUMNS}
)

TRIALS = TableSpec(
    "trials",
    _ROW_COLUMNS + DESCRIPTOR_COLUMNS + PARAM_COLUMNS,
    "one row per finished trial attempt: trials.csv, the report's descriptors, the walker",
)

#: Every table, in the order they are written.
TABLES: tuple[TableSpec, ...] = (TRIALS, *(spec for spec, _ in RECORD_TABLES.values()))


def trial_record(row: TrialRow, desc: TrialDescriptors, params: Any) -> dict[str, Any]:
    """One ``trials`` row as plain values: the trials.csv row, the descriptors, and the
    walker parameters (``params`` None: nulls, the walker is unknown)."""
    out = {c.name: getattr(row, c.name) for c in _ROW_COLUMNS}
    out |= {c: getattr(desc, attr) for c, attr in _DESCRIPTOR_FIELDS.items()}
    for c in PARAM_COLUMNS:
        v = getattr(params, c.name, None) if params is not None else None
        out[c.name] = float(v) if isinstance(v, int | float) and c.type == pa.float64() else v
    return out


def trials_table(records: Sequence[dict[str, Any]]) -> pa.Table:
    """The ``trials`` table from ``trial_record`` rows."""
    return pa.Table.from_pylist(list(records), schema=TRIALS.schema)


def record_table(spec: TableSpec, records: Sequence[Any], key: Any) -> pa.Table:
    """One trial's records as ``spec``'s table; the key columns from ``key`` (a TrialRow
    or the log's TrialInfo: anything with trial, attempt and condition)."""
    n = len(records)
    columns: dict[str, Any] = {k: [getattr(key, k)] * n for k in KEY}
    for c in spec.columns[len(_KEY_COLUMNS) :]:
        columns[c.name] = [getattr(r, c.name) for r in records]
    return pa.Table.from_pydict(columns, schema=spec.schema)


def trial_tables(log: TrialLog, row: TrialRow | None = None) -> dict[str, pa.Table]:
    """Every per-trial table of one trial, keyed by ``row`` (default: the file's own
    TrialInfo): typed tables that pandas and polars take as they are, where
    ``trial_arrays`` gives a dict of loose arrays
    (``trial_tables(read_trial(path))["states"].to_pandas()``)."""
    key = row if row is not None else log.info
    return {
        name: record_table(spec, getattr(log, attr), key)
        for name, (spec, attr) in RECORD_TABLES.items()
    }
