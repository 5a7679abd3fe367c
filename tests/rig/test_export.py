"""`rig export`: the tables read back (pyarrow, pandas) to the values of the report's
trials.csv and of the trial files, and a session with bad files exports what it can."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from rig.backends import VirtualBackend
from rig.cli import export as cli_export
from rig.cli import main
from rig.export import DEFAULT_DIR, FORMATS, TABLES, TRIALS, export_session, trial_tables
from rig.live import LiveDashboard, SinkSpec
from rig.protocol import parse_protocol
from rig.report import ReportOptions, make_report
from rig.runner import Operator, SessionRunner
from rig.session import load_session
from rig.trialfile import read_trial
from tests.rig.protocol_texts import two_conditions
from tests.rig.report_fixtures import TrialSpec, make_session

NAMES = [t.name for t in TABLES]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """Two trials on the virtual robot (one walks, one falls), recorded by the runner."""
    d = tmp_path_factory.mktemp("export") / "session"
    protocol = parse_protocol(two_conditions(1), file="p.yaml")
    dashboard = LiveDashboard(SinkSpec.off())
    runner = SessionRunner(protocol, VirtualBackend(protocol), d, operator=Operator(auto=True),
                           dashboard=dashboard, software_version="test")  # fmt: skip
    runner.run()
    return d


@pytest.fixture(scope="module")
def exported(recorded) -> Path:
    assert main(["export", str(recorded)]) == 0
    return recorded / DEFAULT_DIR


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def _cell(text: str, type_: pa.DataType):
    """A CSV cell as the value of a column of ``type_``."""
    if pa.types.is_integer(type_):
        return int(text)
    if pa.types.is_floating(type_):
        return float(text)
    if pa.types.is_boolean(type_):
        return {"True": True, "False": False}[text]
    return text


def test_parquet_trials_read_back_to_the_values_of_the_reports_trials_csv(recorded, exported):
    report = make_report(recorded, ReportOptions(out=recorded / "r", model=False))
    with open(report.trials_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    table = pq.read_table(exported / "trials.parquet")
    assert table.num_rows == len(rows) == 2
    for name in rows[0]:
        assert name in table.column_names, name
        type_ = table.schema.field(name).type
        got = table.column(name).to_pylist()
        want = [_cell(r[name], type_) for r in rows]
        assert all(_same(g, w) for g, w in zip(got, want, strict=True)), (name, got, want)
    # the same columns first, in the same order; then the trial's walker
    assert table.column_names[: len(rows[0])] == list(rows[0])
    assert set(table.column("T_set_s").to_pylist()) == {0.55}
    assert set(table.column("m_c_kg").to_pylist()) == {0.05, 1.0}


def test_every_per_trial_table_holds_the_trial_files_records(recorded, exported):
    session = load_session(recorded)
    tables = {n: pq.read_table(exported / f"{n}.parquet") for n in NAMES}
    for row in session.trials:
        log = session.read(row)
        for name, attr in [("steps", "steps"), ("heel_strikes", "heel_strikes"),
                           ("states", "states"), ("commands", "commands"),
                           ("events", "events")]:  # fmt: skip
            t = tables[name]
            mine = t.filter(pa.compute.equal(t.column("trial"), row.trial)).to_pylist()
            records = getattr(log, attr)
            assert len(mine) == len(records), (name, row.trial)
            for got, rec in zip(mine, records, strict=True):
                assert got["condition"] == row.condition and got["attempt"] == row.attempt
                for key, value in got.items():
                    if key not in ("trial", "attempt", "condition"):
                        assert _same(value, getattr(rec, key)), (name, key)
    assert tables["steps"].num_rows == sum(pq.read_table(exported / "trials.parquet")
                                           .column("n_steps_logged").to_pylist())  # fmt: skip
    # units are in the names, and in the fields' metadata
    assert tables["states"].schema.field("theta1_dot_rad_s").metadata[b"unit"] == b"rad/s"
    # one row group per trial: reading one trial reads only its part
    assert pq.ParquetFile(exported / "states.parquet").num_row_groups == len(session.trials)


def test_csv_holds_the_same_values_as_parquet_and_pandas_reads_both(recorded, exported, tmp_path):
    assert main(["export", str(recorded), "--format", "csv", "-o", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.csv" for n in NAMES)
    for spec in TABLES:
        parquet = pq.read_table(exported / f"{spec.name}.parquet")
        options = pcsv.ConvertOptions(column_types=spec.schema)
        text = pcsv.read_csv(tmp_path / f"{spec.name}.csv", convert_options=options)
        assert text.column_names == parquet.column_names
        assert text.num_rows == parquet.num_rows
        for name in spec.names:
            want = parquet.column(name).to_pylist()
            got = text.column(name).to_pylist()
            if pa.types.is_floating(spec.schema.field(name).type):  # CSV: nan reads as null
                got = [math.nan if v is None else v for v in got]
            assert all(_same(g, w) for g, w in zip(got, want, strict=True)), (spec.name, name)
        frame = pd.read_csv(tmp_path / f"{spec.name}.csv")
        assert len(frame) == len(pd.read_parquet(exported / f"{spec.name}.parquet"))


def _rig(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_unreadable_files_are_skipped_with_a_warning_and_their_rows_kept(tmp_path, capsys):
    session = make_session(
        tmp_path / "s",
        {1: ["s", TrialSpec(mcap="missing"), "f"], 2: [TrialSpec(mcap="unfinished"), "s"]},
    )
    (session / "trials" / "0003.mcap").write_bytes(b"not an mcap file at all")
    rc, out, err = _rig(capsys, "export", str(session))
    assert rc == 0, err
    assert out.strip() == str(session / DEFAULT_DIR)
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 3
    assert any("trial 2:" in w and "missing" in w for w in warnings)
    assert any("trial 3:" in w for w in warnings)
    assert any("trial 4:" in w and "unfinished" in w for w in warnings)
    assert "3 trial files skipped" in err
    trials = pq.read_table(session / DEFAULT_DIR / "trials.parquet")
    assert trials.column("trial").to_pylist() == [1, 2, 3, 4, 5]
    assert trials.column("mcap_data").to_pylist() == [
        "ok", "missing", "unreadable", "unfinished", "ok",
    ]  # fmt: skip
    steps = pq.read_table(session / DEFAULT_DIR / "steps.parquet")
    assert sorted(set(steps.column("trial").to_pylist())) == [1, 5]
    assert steps.num_rows == 12 + 12


def test_a_session_whose_files_cannot_be_read_fails_in_one_line_and_writes_nothing(
    tmp_path, capsys
):
    session = make_session(tmp_path / "s", {1: [TrialSpec(mcap="missing")] * 2})
    rc, out, err = _rig(capsys, "export", str(session), "-o", str(tmp_path / "out"))
    assert rc == 1
    assert err.strip().splitlines()[-1].startswith("rig export: error: ")
    assert "none of the 2 trial files could be read" in err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


@pytest.mark.parametrize("what", ["no such dir", "empty session"])
def test_what_is_not_an_exportable_session_is_a_usage_error(tmp_path, capsys, what):
    d = tmp_path / "nope" if what == "no such dir" else make_session(tmp_path / "s")
    rc, out, err = _rig(capsys, "export", str(d))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rig export: error: "), err
    assert ("no such session directory" if what == "no such dir" else "nothing to export") in err


def test_an_export_that_fails_half_way_leaves_the_previous_files(tmp_path, monkeypatch):
    session = make_session(tmp_path / "s", {1: ["s", "f"]})
    first = export_session(session)
    before = {p.name: p.read_bytes() for p in first.out.iterdir()}

    import rig.export.session as es

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(es, "trials_table", broken)
    with pytest.raises(es.ExportError, match="No space left on device"):
        export_session(session)
    assert {p.name: p.read_bytes() for p in first.out.iterdir()} == before


def test_the_command_line_offers_the_packages_formats():
    assert cli_export.FORMATS == FORMATS
    assert cli_export.DEFAULT_DIR == DEFAULT_DIR
    assert TRIALS.name == "trials"


def test_a_lone_trial_file_gives_its_tables_keyed_by_its_own_metadata(tmp_path):
    session = make_session(tmp_path / "s", {1: ["s"], 2: ["f"]})
    log = read_trial(session / "trials" / "0002.mcap")
    tables = trial_tables(log)
    assert tables["steps"].column("period_s").to_pylist() == [s.period_s for s in log.steps]
    assert set(tables["states"].column("trial").to_pylist()) == {2}
    assert set(tables["states"].column("condition").to_pylist()) == {2}
    assert tables["states"].to_pandas()["l1_m"].tolist() == [s.l1_m for s in log.states]
