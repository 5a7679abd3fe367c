"""The ``rig`` command line, in process and as a subprocess: what each command prints, its exit
status, and every error as one line."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rig.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("rig ")


def test_sim_json_has_the_steady_gait_fields(capsys):
    assert main(["sim", "--preset", "model1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "speed_m_s",
        "restored_energy_j",
        "specific_resistance",
        "step_period_s",
        "step_length_m",
        "stable",
        "eigenvalues_abs",
        "fixed_point",
    ):
        assert key in out
    assert out["stable"] is True
    assert 0.85 < out["speed_m_s"] < 0.95


def test_sim_set_takes_paper_symbols(capsys):
    assert main(["sim", "--preset", "model1", "--set", "A=0.10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["speed_m_s"] > 0.93


def test_sim_reports_a_failure_with_its_reason(capsys):
    """No pumping, no gait: the default guess falls and so does the continuation to A = 0,
    which says how far it got."""
    assert main(["sim", "--set", "A=0.0", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["walks"] is False and out["failure"]
    assert "continuation in" in out["detail"] and "of the way" in out["detail"]


def test_sim_reports_an_unstable_gait_as_unstable(capsys):
    """R = 0.2: continuation finds the gait, with a step-map eigenvalue outside the unit
    circle (MODEL-NOTES: nothing walks for long at R <= 0.2)."""
    assert main(["sim", "--set", "R=0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["walks"] is True and out["stable"] is False
    assert out["eigenvalues_abs"][0] > 1.0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["sim", "--set", "bogus=1"], "unknown walker parameter 'bogus'"),
        (["sim", "--set", "A"], "needs the form name=value"),
        (["sim", "--set", "A=big"], "is not a number"),
    ],
)
def test_bad_parameters_are_one_line_usage_errors(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--slcan", "--inject", "drop=2"], "drop=2.0 is a probability"),
        (["--slcan", "--inject", "nonsense=1"], "--inject: unknown setting 'nonsense'"),
        (["--slcan", "--realism", "watchdog=1"], "unknown setting 'watchdog'"),
        (["--slcan", "--set", "m_c"], "needs the form name=value"),
    ],
)
def test_bad_virtual_board_arguments_are_one_line_and_exit_2(capsys, argv, message):
    assert main(["virtual-board", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert err.startswith("rig virtual-board: error: "), err


def _served_board(monkeypatch, capsys, *argv):
    """Run ``rig virtual-board --slcan ARGV`` up to the real-time loop (not into it):
    the board it built and the ready line it printed."""
    import types

    import drivers.virtual.board as board_mod
    import drivers.virtual.realtime as realtime

    built = []

    class Spy(board_mod.VirtualBoard):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self)

    done = types.SimpleNamespace(ticks=0, late_p99_s=0.0, late_max_s=0.0, resyncs=0)
    monkeypatch.setattr(realtime, "warm_up", lambda *args, **kwargs: 0)
    monkeypatch.setattr(realtime, "run_realtime", lambda *args, **kwargs: done)
    monkeypatch.setattr(board_mod, "VirtualBoard", Spy)
    assert main(["virtual-board", "--slcan", *argv]) == 0
    (board,) = built
    return board, capsys.readouterr().err


def test_a_virtual_board_carries_a_protocols_hidden_truth(monkeypatch, capsys):
    from rig.protocol import load_protocol

    path = Path(__file__).parents[2] / "protocols" / "virtual_paper_lab.yaml"
    truth = load_protocol(path).truth
    assert truth.launch is not None and truth.disturbance.active
    board, err = _served_board(monkeypatch, capsys, "--truth", str(path))
    assert board.truth == truth
    assert board.launch_distribution == truth.launch  # not --launch-spread's
    assert board.plant.disturbance == truth.disturbance
    assert f"a hidden truth from {path}" in err
    assert "sigma" not in err  # named, never shown


def test_a_virtual_board_takes_a_sessions_truth_file_over_its_nominal_walker(
    monkeypatch, capsys, tmp_path
):
    (tmp_path / "virtual_truth.yaml").write_text("R: 0.46\n")
    board, _ = _served_board(monkeypatch, capsys, "--truth", str(tmp_path / "virtual_truth.yaml"))
    assert board.params.R_m == 0.5  # the firmware's walker, as the host knows it
    assert board.plant_params.R_m == 0.46  # the robot's


@pytest.mark.parametrize(
    "text, message",
    [
        (None, "No such file or directory"),
        ("nonsense_parameter: 1\n", "not a protocol nor a virtual_truth.yaml"),
        ("[1, 2\n", "not YAML"),
        ("launch: {sigma_theta_1_rad: 0.1, wobble: 2}\n", "not a protocol nor a virtual_truth"),
        ((Path(__file__).parents[2] / "protocols" / "demo.yaml").read_text(), "holds no truth"),
        ("name: x\nconditions: [{l_6: 0.1}]\n", "problem(s) (rig validate lists them), the first"),
    ],
)
def test_a_bad_truth_file_is_one_line_and_exit_2(capsys, tmp_path, text, message):
    path = tmp_path / "truth.yaml"
    if text is not None:
        path.write_text(text)
    assert main(["virtual-board", "--slcan", "--truth", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert err.startswith(f"rig virtual-board: error: --truth {path}: "), err


def test_a_virtual_board_without_a_pseudo_terminal_is_one_line_and_exit_1(capsys, monkeypatch):
    import drivers.virtual.realtime as realtime
    import drivers.virtual.slcan as slcan

    def no_pty():
        raise OSError(24, "Too many open files")

    monkeypatch.setattr(realtime, "warm_up", lambda *args, **kwargs: 0)
    monkeypatch.setattr(slcan, "PtySlcanPort", no_pty)
    assert main(["virtual-board", "--slcan"]) == 1
    err = capsys.readouterr().err
    assert err == "rig virtual-board: error: cannot open a pseudo-terminal: Too many open files\n"


def test_rig_validate_imports_none_of_the_heavy_packages():
    """A protocol is checked in a fraction of a second: no numerics, no CAN database, no
    statistics, no package metadata (the version) are imported for it."""
    heavy = ["numpy", "scipy", "numba", "cantools", "can", "statsmodels", "importlib.metadata"]
    code = (
        "import sys; from rig.cli import main; rc = main(['validate', 'protocols/demo.yaml']); "
        f"print([m for m in {heavy!r} if m in sys.modules]); sys.exit(rc)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert r.returncode == 0, r.stderr
    ok, imported = r.stdout.splitlines()
    assert ok.startswith("protocols/demo.yaml: ok: ") and imported == "[]", r.stdout


def test_unknown_command_exits_2():
    r = subprocess.run([sys.executable, "-m", "rig.cli", "frob"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "invalid choice" in r.stderr


def test_sweep_writes_csv_and_plot(tmp_path):
    rc = main(
        [
            "sweep",
            "--preset",
            "model1",
            "--theta-c",
            "1.18",
            "--m-c",
            "0.1",
            "--l6",
            "0,0.05",
            "--out",
            str(tmp_path),
            "--workers",
            "1",
        ]
    )
    assert rc == 0
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("m_c_kg,l_6_m,theta_c_rad,walks")
    assert len(rows) == 3
    png = tmp_path / "sweep_theta_c_+1.18.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["sim", "--steps", "-3"], "argument --steps: -3 is below 1"),
        (["sim", "--steps", "x"], "argument --steps: 'x' is not an integer"),
        (["run", "p.yaml", "--silence-ms", "nan"], "argument --silence-ms: nan is not a finite"),
        (["run", "p.yaml", "--silence-ms", "inf"], "argument --silence-ms: inf is not a finite"),
        (["run", "p.yaml", "--silence-ms", "-1"], "argument --silence-ms: -1 is below 5"),
        (["run", "p.yaml", "--pace", "0"], "argument --pace: 0 is below 0.01"),
        (["run", "p.yaml", "--seed", "-1"], "argument --seed: -1 is below 0"),
        (["report", "s", "--model-trials", "0"], "argument --model-trials: 0 is below 1"),
        (["sweep", "--workers", "0"], "argument --workers: 0 is below 1"),
        (["predict", "p.yaml", "--trials", "0"], "argument --trials: 0 is below 1"),
        (["predict", "p.yaml", "--trials", "1000001"], "argument --trials: 1000001 is above 1e+06"),
        (["predict", "p.yaml", "--trials", "2.5"], "argument --trials: '2.5' is not an integer"),
        (["predict", "p.yaml", "--scheduler", "tcp://h"], "is not a Dask scheduler address"),
        (["report", "s", "--scheduler", "h:0"], "is not a Dask scheduler address"),
    ],
)
def test_impossible_numbers_are_one_line_usage_errors(argv, needle):
    r = subprocess.run([sys.executable, "-m", "rig.cli", *argv], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and needle in r.stderr, r.stderr


def _rig(*argv: str, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rig.cli", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


def test_a_session_whose_attempts_all_abort_exits_non_zero_with_the_count(
    tmp_path, faulty_protocol
):
    r = _rig("run", str(faulty_protocol), "--out", str(tmp_path / "logs"))
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("rig run: error: 4 of 4 attempts aborted: board_silent x4; "), last
    assert "--silence-ms" in last  # what to do about it
    # the session is on disk all the same, its path printed
    assert (tmp_path / "logs").exists() and r.stdout.strip()


def test_printed_paths_are_never_wrapped_off_a_terminal(tmp_path, short_protocol):
    """A long session path stays on one line, to copy, when stderr is not a terminal."""
    out = tmp_path / ("a-rather-long-folder-name-for-the-sessions-of-this-lab" * 2)
    r = _rig("run", str(short_protocol), "--out", str(out))
    assert r.returncode == 0, r.stderr
    session = r.stdout.strip()
    assert f"session: {session}\n" in r.stderr


def test_an_out_that_cannot_hold_a_session_is_one_line(tmp_path, read_only, short_protocol):
    p = str(short_protocol)
    (tmp_path / "a-file").write_text("not a folder")
    r = _rig("run", p, "--out", str(tmp_path / "a-file"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "cannot create a session in" in r.stderr and "choose another --out" in r.stderr
    locked = tmp_path / "locked"
    locked.mkdir()
    read_only(locked)
    r = _rig("run", p, "--out", str(locked / "logs"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "Read-only file system" in r.stderr or "Permission denied" in r.stderr


def test_resume_of_a_read_only_or_busy_session_is_one_line(tmp_path, read_only, short_protocol):
    from rig.session import SessionWriter

    p = str(short_protocol)
    r = _rig("run", p, "--out", str(tmp_path / "logs"))
    assert r.returncode == 0, r.stderr
    d = r.stdout.strip()
    with SessionWriter(d):  # another rig run holds it
        r = _rig("run", "--resume", d)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"{d} is being written by pid" in r.stderr and "wait for that run" in r.stderr
    read_only(tmp_path / "logs")
    r = _rig("run", "--resume", d)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "must be writable" in r.stderr


def test_run_report_writes_the_sessions_report_with_rig_reports_defaults(tmp_path, short_protocol):
    """``rig run --report`` ends as ``rig report SESSION`` would: the same files, the path
    of index.html printed after the session's."""
    short_protocol.write_text(short_protocol.read_text() + "model: {trials: 20}\n")
    env = {**os.environ, "WALKER_RIG_CACHE": str(tmp_path / "cache")}
    r = _rig("run", str(short_protocol), "--out", str(tmp_path / "logs"), "--report", env=env)
    assert r.returncode == 0, r.stderr
    session, index = r.stdout.strip().splitlines()
    assert Path(index) == Path(session) / "report" / "index.html" and Path(index).is_file()
    report = Path(session) / "report"
    for name in ("report.md", "conditions.csv", "trials.csv"):
        assert (report / name).is_file(), name
    with open(report / "conditions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [row["label"] for row in rows] == ["walks", "falls"]
    assert all(row["model_p"] not in ("", "nan") for row in rows)  # the model is on
    assert [row["model_trials"] for row in rows] == ["20", "20"]  # the protocol's model.trials
    # 20 launches each, cached; and the paper's claims' own (a condition is its Model 2,
    # whose "more than 8 steps" walks the launches to 9)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 3
