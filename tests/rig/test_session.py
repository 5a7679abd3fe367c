"""Session layout, the index files (session.yaml, trials.csv), and reading a session back."""

from __future__ import annotations

import csv
import dataclasses
import os
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from rig import session as session_mod
from rig.records import (
    CommandSample,
    HeelStrike,
    StateSample,
    Step,
    TrialEvent,
    TrialInfo,
    TrialLog,
    TrialResult,
)
from rig.session import (
    COLUMNS,
    SessionError,
    SessionLockedError,
    SessionWriter,
    TrialRow,
    load_session,
    new_session_dir,
    read_trials_csv,
    remaining,
    session_id,
    trial_relpath,
)
from rig.trialfile import TrialFileError, TrialRecorder, read_trial, trial_arrays

FIXED = [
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
]


def info(trial: int, attempt: int = 1, **kw) -> TrialInfo:
    return TrialInfo(
        trial=trial,
        condition=1 + trial % 3,
        condition_label=f"m_c=0.05, l_6={0.1 + trial / 100:.2f}",
        overrides={"m_c": 0.05, "l_6": 0.1 + trial / 100},
        m_c_kg=0.05,
        l_6_m=0.1 + trial / 100,
        theta_c_rad=0.1 / 3,
        repetition=1 + trial // 3,
        seed=1000 + trial,
        attempt=attempt,
        **kw,
    )


def result(outcome: str = "success", steps: int = 12) -> TrialResult:
    return TrialResult(
        outcome=outcome,
        reason={"success": "track_end", "fall": "hip_too_low", "abort": "operator"}[outcome],
        steps=steps,
        distance_m=2.0 / 3,
        duration_s=6.25,
        mean_speed_m_s=0.32,
        mean_stride_m=0.1 + 1e-12,
        detail='said "stop", then, left' if outcome == "abort" else "",
    )


def one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert "\n" not in msg and msg
    return msg


# --- layout ---------------------------------------------------------------------------------


def test_session_id_format():
    assert re.fullmatch(r"\d{8}-\d{6}-demo", session_id("demo"))
    assert session_id("my run/1 ünï", when=0).endswith("-my-run-1-n")
    assert re.fullmatch(r"\d{8}-\d{6}", session_id("  "))


def fixed_id(name: str, when: float | None = None) -> str:
    return f"20261213-142501-{name}"


def test_session_dirs_are_unique_within_a_second(tmp_path, monkeypatch):
    monkeypatch.setattr(
        session_mod, "session_id", lambda name, when=None: f"20261213-142501-{name}"
    )
    dirs = [new_session_dir(tmp_path / "logs", "demo") for _ in range(3)]
    assert [d.name for d in dirs] == [
        "20261213-142501-demo",
        "20261213-142501-demo-2",
        "20261213-142501-demo-3",
    ]
    assert all((d / "trials").is_dir() for d in dirs)


def test_real_clock_ids_are_unique(tmp_path):
    dirs = {new_session_dir(tmp_path, "x") for _ in range(5)}
    assert len(dirs) == 5


def test_trial_paths():
    assert trial_relpath(1) == "trials/0001.mcap"
    assert trial_relpath(12, 1) == "trials/0012.mcap"
    assert trial_relpath(12, 3) == "trials/0012-3.mcap"


# --- session.yaml ---------------------------------------------------------------------------


def test_session_yaml_round_trip(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    meta = {
        "protocol": {"name": "demo", "conditions": [{"m_c": 0.05, "l_6": 0.17}], "reps": 3},
        "software": {"version": "0.1.0", "mcap": "1.6.0"},
        "backend": "virtual",
        "seed": 42,
        "theta_c": 1 / 3,
        "note": "ünïcode: fine",
    }
    w = SessionWriter(d)
    w.write_session(meta)
    assert load_session(d).meta == meta
    w.write_session({**meta, "seed": 43})  # rewritten in place
    assert load_session(d).meta["seed"] == 43
    assert sorted(p.name for p in d.iterdir()) == [
        ".lock", "session.yaml", "trials", "trials.csv"
    ]  # fmt: skip


# --- trials.csv -----------------------------------------------------------------------------


def test_trials_csv_columns_and_typed_rows(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    w.write_session({"name": "demo"})
    with open(d / "trials.csv", newline="") as f:
        assert next(csv.reader(f)) == list(COLUMNS)  # header from the start
    pairs = [(info(1), result()), (info(2), result("abort")), (info(2, 2), result("fall", 3))]
    for i, r in pairs:
        w.append_trial(i, r, trial_relpath(i.trial, i.attempt))
    with open(d / "trials.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[: len(FIXED)] == FIXED
    assert header[len(FIXED) :] == ["attempt", "condition_label", "seed", "detail", "t_start_s"]
    s = load_session(d)
    assert s.dir == d and len(s.trials) == 3
    for row, (i, r) in zip(s.trials, pairs, strict=True):
        assert row == TrialRow.of(i, r, trial_relpath(i.trial, i.attempt))
        for f in dataclasses.fields(row):
            want = {"int": int, "float": float, "str": str}[f.type]
            assert type(getattr(row, f.name)) is want, f.name
    assert s.trials[1].detail == 'said "stop", then, left'
    assert s.trials[2].mcap == "trials/0002-2.mcap"
    # the resume rule: trial 1 walked, trial 2 walked at its second attempt; 3 never ran
    plan = [SimpleNamespace(trial=k) for k in (1, 2, 3)]
    assert [(t.planned.trial, t.attempt, t.rig_aborts) for t in remaining(s.trials, plan, 2)] == [
        (3, 1, 0)
    ]


def test_a_failed_append_leaves_the_old_file_intact(tmp_path, monkeypatch):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    w.append_trial(info(1), result(), trial_relpath(1))
    before = (d / "trials.csv").read_bytes()

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(session_mod.os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space"):
        w.append_trial(info(2), result(), trial_relpath(2))
    monkeypatch.undo()
    assert (d / "trials.csv").read_bytes() == before
    assert sorted(os.listdir(d)) == [".lock", "trials", "trials.csv"]  # no temporary file
    assert len(w.rows) == 1
    w.append_trial(info(2), result(), trial_relpath(2))  # and the next one works
    assert [r.trial for r in read_trials_csv(d / "trials.csv")] == [1, 2]


def test_a_write_cut_short_leaves_the_old_file_intact(tmp_path, monkeypatch):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    w.append_trial(info(1), result(), trial_relpath(1))
    before = (d / "trials.csv").read_bytes()

    def broken_fsync(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(session_mod.os, "fsync", broken_fsync)
    with pytest.raises(OSError):
        w.append_trial(info(2), result(), trial_relpath(2))
    assert (d / "trials.csv").read_bytes() == before
    assert sorted(os.listdir(d)) == [".lock", "trials", "trials.csv"]


def test_resume_keeps_the_rows(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    SessionWriter(d).append_trial(info(1), result(), trial_relpath(1))
    w = SessionWriter(d)  # a resumed session
    w.append_trial(info(2), result(), trial_relpath(2))
    assert [r.trial for r in w.rows] == [1, 2]


def test_prepare_trial_path_sets_a_killed_recording_aside(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    p = w.prepare_trial_path(1)
    assert p == d / "trials" / "0001.mcap" and not p.exists()
    p.write_bytes(b"killed run")
    assert w.prepare_trial_path(1) == p and not p.exists()
    assert (d / "trials" / "0001.killed.mcap").read_bytes() == b"killed run"
    p.write_bytes(b"killed again")
    w.prepare_trial_path(1)
    assert (d / "trials" / "0001.killed-2.mcap").read_bytes() == b"killed again"
    w.append_trial(info(1), result(), trial_relpath(1))
    with pytest.raises(SessionError, match="already finished") as e:
        w.prepare_trial_path(1)
    one_line(e)
    assert w.prepare_trial_path(1, 2) == d / "trials" / "0001-2.mcap"


# --- errors ---------------------------------------------------------------------------------


def test_missing_session_dir(tmp_path):
    with pytest.raises(SessionError) as e:
        load_session(tmp_path / "nope")
    assert "no such session directory" in one_line(e) and "nope" in str(e.value)


def test_missing_session_yaml_and_trials_csv(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    SessionWriter(d)
    with pytest.raises(SessionError, match="session.yaml") as e:
        load_session(d)
    one_line(e)
    SessionWriter(d).write_session({"a": 1})
    (d / "trials.csv").unlink()
    with pytest.raises(SessionError, match="no trials.csv") as e:
        load_session(d)
    one_line(e)


HEADER = ",".join(COLUMNS) + "\n"


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "unexpected header"),
        ("trial,outcome\n1,success\n", "unexpected header"),
        (HEADER + "1,1,0.05\n", "line 2"),
        (HEADER + ",".join(["x"] * len(COLUMNS)) + "\n", "bad trial 'x'"),
        (
            ",".join(COLUMNS) + "\n" + ",".join(["1"] * (len(COLUMNS) + 2)) + "\n",
            "wrong number of fields",
        ),
        (
            HEADER
            + "1,1,0.05,0.17,1.18,1,crashed,x,0,0.0,0.0,nan,nan,trials/0001.mcap"
            + ",1,c,0,,0.0\n",
            "line 2: unknown outcome 'crashed' \\(one of success, fall, abort\\)",
        ),
    ],
    ids=["empty", "header", "short-row", "bad-int", "long-row", "unknown-outcome"],
)
def test_corrupt_trials_csv(tmp_path, text, match):
    d = new_session_dir(tmp_path, "demo")
    SessionWriter(d).write_session({})
    (d / "trials.csv").write_text(text)
    with pytest.raises(SessionError, match=match) as e:
        load_session(d)
    assert "trials.csv" in one_line(e)
    with pytest.raises(SessionError):
        SessionWriter(d)  # resuming onto it refuses too, rather than overwriting


def test_corrupt_session_yaml(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    SessionWriter(d)
    (d / "session.yaml").write_text("a: [1, 2\nb: {")
    with pytest.raises(SessionError, match="unreadable") as e:
        load_session(d)
    one_line(e)
    (d / "session.yaml").write_text("- a list\n")
    with pytest.raises(SessionError, match="not a mapping"):
        load_session(d)


def test_missing_or_bad_mcap(tmp_path):
    with pytest.raises(TrialFileError, match="no such MCAP file") as e:
        read_trial(tmp_path / "trials" / "0001.mcap")
    one_line(e)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(TrialFileError, match="not an MCAP file") as e:
        read_trial(bad)
    one_line(e)
    bad.write_bytes(b"")
    with pytest.raises(TrialFileError, match="not an MCAP file") as e:
        read_trial(bad)
    one_line(e)


# --- a whole session ------------------------------------------------------------------------


def record_trial(w: SessionWriter, i: TrialInfo, r: TrialResult, n: int = 300) -> TrialLog:
    path = w.prepare_trial_path(i.trial, i.attempt)
    log = TrialLog(info=i, result=r)
    with TrialRecorder.open(path, i, {"version": "test"}) as rec:
        for k in range(n):
            t = 10.0 + k * 1e-3
            s = StateSample(t, k * 1e-3, 0.2, 0.2, 0.0, 0.0, 0.0, k / n, -k / n, 1.0, -1.0, 1)
            c = CommandSample(t, k * 1e-3, "TRACK", 0.2, 0.2, 0.0, 1)
            rec.state(s)
            rec.command(c)
            log.states.append(s)
            log.commands.append(c)
            if k % 100 == 99:
                h = HeelStrike(t, k * 1e-3, k * 1e-3, t, 2 - k // 100 % 2, k // 100, k // 100)
                st = Step(k // 100, h.foot, h.t_trial_s, 0.1, 0.17, t)
                rec.heel_strike(h)
                rec.step(st)
                log.heel_strikes.append(h)
                log.steps.append(st)
        ev = TrialEvent(t, k * 1e-3, r.outcome, r.reason)
        rec.event(ev)
        log.events.append(ev)
        rec.finish(r)
    w.append_trial(i, r, trial_relpath(i.trial, i.attempt))
    return log


def test_session_round_trip_and_arrays(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    w.write_session({"name": "demo"})
    logs = [record_trial(w, info(1), result()), record_trial(w, info(2), result("fall", 3))]
    s = load_session(d)
    assert [s.read(row) for row in s.trials] == logs
    a = trial_arrays(s.read(s.trials[0]))
    assert a["state.t_trial_s"].dtype == np.float64 and a["state.t_trial_s"].shape == (300,)
    assert np.allclose(np.diff(a["state.t_host_s"]), 1e-3)
    assert a["state.stance_leg"].dtype == np.int64
    assert a["command.mode"][0] == "TRACK" and a["command.clamped"].dtype == np.bool_
    assert a["heel_strike.t_trial_s"].tolist() == [h.t_trial_s for h in logs[0].heel_strikes]
    assert a["step.period_s"].tolist() == [0.1, 0.1, 0.1]
    assert a["step.stride_m"].shape == (3,)
    assert a["event.kind"].tolist() == ["success"]
    assert "frame.data" not in a and a["frame.t_host_s"].shape == (0,)


def test_arrays_of_an_empty_trial(tmp_path):
    a = trial_arrays(TrialLog(info=info(1)))
    assert a["state.t_trial_s"].shape == (0,) and a["state.t_trial_s"].dtype == np.float64
    assert a["step.index"].dtype == np.int64


# --- one writer per session ---------------------------------------------------------------


def test_a_second_writer_is_refused_and_names_the_holder(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    with pytest.raises(SessionLockedError, match=rf"{d} is being written by pid {os.getpid()} on"):
        SessionWriter(d)
    w.close()
    SessionWriter(d).close()  # once the first let go, the next may write
    with SessionWriter(d):
        assert read_trials_csv(d / "trials.csv") == []  # a reader needs no lock


def test_the_lock_is_held_across_processes_and_dropped_when_its_holder_dies(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    code = (
        "import sys, time; from rig.session import SessionWriter; "
        f"w = SessionWriter({str(d)!r}); print('locked', flush=True); time.sleep(60)"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(SessionLockedError, match=f"pid {p.pid} on"):
            SessionWriter(d)
    finally:
        p.kill()
        p.wait(timeout=10)
    w = SessionWriter(d)  # kill -9 released it; the file still named the dead holder
    assert w.stale_lock is not None and w.stale_lock.startswith(f"pid {p.pid} on")
    w.close()
    w = SessionWriter(d)
    assert w.stale_lock is None  # a clean close leaves nothing stale behind
    w.close()


def test_a_read_only_session_is_one_line(tmp_path, read_only):
    d = new_session_dir(tmp_path, "demo")
    SessionWriter(d).close()
    read_only(d)
    with pytest.raises(SessionError, match="must be writable"):
        SessionWriter(d)


def test_the_resume_rule_counts_rig_aborts_not_the_operators(tmp_path):
    d = new_session_dir(tmp_path, "demo")
    w = SessionWriter(d)
    silent = dataclasses.replace(result("abort"), reason="board_silent")
    w.append_trial(info(1), silent, trial_relpath(1))
    w.append_trial(info(1, 2), silent, trial_relpath(1, 2))
    w.append_trial(info(2), result("abort"), trial_relpath(2))  # the operator's stop
    plan = [SimpleNamespace(trial=k) for k in (1, 2)]
    # trial 1: two rig aborts; with one retry allowed it is done, with two it runs again
    assert [(t.planned.trial, t.attempt) for t in remaining(w.rows, plan, 1)] == [(2, 2)]
    assert [(t.planned.trial, t.attempt, t.rig_aborts) for t in remaining(w.rows, plan, 2)] == [
        (1, 3, 2),
        (2, 2, 0),
    ]
