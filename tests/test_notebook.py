"""docs/session_notebook.ipynb runs, top to bottom, on a session this test records and
exports, and redraws the report's period figure of the trial the report chose: so the
notebook cannot rot unnoticed (CI runs it with the rest of the suite)."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from traitlets.config import Config

from rig.cli import main
from rig.report import ReportOptions, make_report
from tests.rig.report_fixtures import TrialSpec, make_session

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "session_notebook.ipynb"


@pytest.fixture
def session(tmp_path) -> Path:
    """Five trials recorded with the rig's own writers: walks, a fall, an abort, a missing
    file (its row only); condition 2's second trial walks the most steps."""
    d = make_session(
        tmp_path / "logs" / "20261216-120000-notebook",
        {1: ["s", "f", "a"], 2: [TrialSpec(mcap="missing"), TrialSpec(steps=14)]},
    )
    assert main(["export", str(d)]) == 0
    return d


def _run(session: Path | None, monkeypatch, cwd: Path) -> nbformat.NotebookNode:
    """The notebook executed in a kernel started in ``cwd``; ``session`` None: unset."""
    if session is None:
        monkeypatch.delenv("WALKER_RIG_SESSION", raising=False)
    else:
        monkeypatch.setenv("WALKER_RIG_SESSION", str(session))
    # the kernel is this interpreter's: its kernelspec names "python", found on PATH
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # a kernel on Unix sockets, not loopback TCP: no port to find free on a shared machine
    sockets = Config({"KernelManager": {"transport": "ipc", "ip": str(cwd / "kernel")}})
    client = NotebookClient(
        nb, timeout=120, kernel_name="python3", config=sockets,
        resources={"metadata": {"path": str(cwd)}},
    )  # fmt: skip
    client.execute()
    return nb


def _text(nb) -> str:
    return "".join(
        out.get("text", "")
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.output_type == "stream"
    )


def test_the_notebook_redraws_the_reports_period_figure(session, monkeypatch, tmp_path):
    nb = _run(session, monkeypatch, tmp_path)
    report = make_report(session, ReportOptions(out=tmp_path / "report", model=False)).report
    text = _text(nb)
    chosen = report.chosen
    assert chosen is not None and chosen.row.trial == 5
    m = re.search(r"trial (\d+) attempt (\d+): (\w+), (\d+) steps, mean period ([\d.]+) s", text)
    assert m, text
    assert (int(m[1]), int(m[2])) == (chosen.row.trial, chosen.row.attempt)
    assert (m[3], int(m[4])) == (chosen.row.outcome, chosen.row.steps)
    assert float(m[5]) == pytest.approx(chosen.desc.mean_period_s, abs=5e-5)
    assert ": 1/2 successes" in text  # condition 1: s, f, a (the abort is not counted)
    assert ": 2/2 successes" in text  # condition 2: the missing file keeps its row
    images = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if "image/png" in out.get("data", {})
    ]
    assert len(images) == 1
    errors = [o.text for c in nb.cells for o in c.get("outputs", []) if o.get("name") == "stderr"]
    assert errors == []  # no warning either


def test_without_the_variable_it_takes_the_newest_session_in_logs(session, monkeypatch, tmp_path):
    older = make_session(session.parent / "20261215-090000-older", {1: ["f"]})
    assert main(["export", str(older)]) == 0
    docs = session.parent.parent / "docs"  # as Jupyter runs it: in the notebook's folder
    docs.mkdir()
    nb = _run(None, monkeypatch, docs)
    assert f"session {session}" in _text(nb)
