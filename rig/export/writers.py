"""The export's files: one Parquet or CSV file per table, written trial by trial.

Both writers take a table's schema, then one pyarrow Table per trial, so a session is
never held in memory whole (one trial's time series at a time). Each writes to a
temporary name beside its file and ``commit`` renames it into place, so an export that
fails half way leaves the previous export's files, never a torn one.

Parquet: zstd-compressed, one row group per trial (a trial is read back alone cheaply),
the units in each field's metadata. CSV: a header row, then the rows; pyarrow's writer
(floats in the shortest text that reads back to the same double, ``true``/``false``,
``nan`` for NaN and an empty cell for a missing value), readable by pandas and polars.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Protocol

import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

FORMATS: tuple[str, ...] = ("parquet", "csv")


class TableWriter(Protocol):
    """One table's file, written in parts."""

    path: Path

    def write(self, table: pa.Table) -> None: ...

    def commit(self) -> None:
        """Close the file and move it into place."""

    def discard(self) -> None:
        """Close and delete the unfinished file."""


class _Temporary:
    """A file written under ``.NAME.partial`` and renamed to NAME on commit."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.name}.partial")

    def _close(self) -> None:  # the subclass's
        raise NotImplementedError

    def commit(self) -> None:
        self._close()
        os.replace(self.partial, self.path)

    def discard(self) -> None:
        with contextlib.suppress(Exception):
            self._close()
        with contextlib.suppress(OSError):
            self.partial.unlink()


class ParquetTableWriter(_Temporary):
    def __init__(self, path: Path, schema: pa.Schema) -> None:
        super().__init__(path)
        self._w = pq.ParquetWriter(self.partial, schema, compression="zstd")

    def write(self, table: pa.Table) -> None:
        if table.num_rows:  # one row group per trial; none for a trial without rows
            self._w.write_table(table)

    def _close(self) -> None:
        self._w.close()


class CsvTableWriter(_Temporary):
    def __init__(self, path: Path, schema: pa.Schema) -> None:
        super().__init__(path)
        self._w = pcsv.CSVWriter(self.partial, schema)

    def write(self, table: pa.Table) -> None:
        if table.num_rows:
            self._w.write_table(table)

    def _close(self) -> None:
        self._w.close()


def open_writer(fmt: str, out: Path, name: str, schema: pa.Schema) -> TableWriter:
    """The writer of table ``name`` as ``out/NAME.parquet`` or ``out/NAME.csv``."""
    if fmt == "parquet":
        return ParquetTableWriter(out / f"{name}.parquet", schema)
    if fmt == "csv":
        return CsvTableWriter(out / f"{name}.csv", schema)
    raise ValueError(f"unknown format {fmt!r} (one of {', '.join(FORMATS)})")
