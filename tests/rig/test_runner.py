"""The session runner on the virtual robot: outcomes, recording, retries, Ctrl-C, resume."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.backends import VirtualBackend
from rig.live import LiveDashboard, SinkSpec
from rig.protocol import parse_protocol
from rig.runner import Operator, SessionRunner
from rig.session import COLUMNS, load_session
from rig.trialfile import read_trial
from tests.rig.protocol_texts import two_conditions

PROTOCOL = two_conditions(2)


def run_session(tmp_path: Path, text: str = PROTOCOL) -> tuple[Path, object]:
    protocol = parse_protocol(text, file="test.yaml")
    d = tmp_path / "session"
    runner = SessionRunner(
        protocol,
        VirtualBackend(protocol),
        d,
        operator=Operator(auto=True),
        dashboard=LiveDashboard(SinkSpec.off()),
        software_version="test",
    )
    return d, runner.run()


def rows(d: Path) -> list[dict]:
    with open(d / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_session_records_every_trial_with_an_explicit_outcome(tmp_path: Path) -> None:
    d, summary = run_session(tmp_path)
    got = rows(d)
    assert list(got[0])[: len(COLUMNS[:14])] == list(COLUMNS[:14])
    assert [r["trial"] for r in got] == ["1", "2", "3", "4"]
    walks = [r for r in got if r["condition_label"] == "walks"]
    falls = [r for r in got if r["condition_label"] == "falls"]
    assert all(r["outcome"] == "success" and r["reason"] == "max_steps" for r in walks)
    assert all(r["steps"] == "5" for r in walks)
    assert all(r["outcome"] == "fall" for r in falls)
    assert all(r["reason"] in ("step_timeout", "leg_angle_limit", "hip_too_low") for r in falls)
    assert summary.tally.as_dict() == {"walks": (2, 2), "falls": (0, 2)}
    # each MCAP holds the trial: metadata, result, heel strikes and steps agreeing with the row
    for r in got:
        log = read_trial(d / r["mcap"])
        assert log.result is not None and log.result.outcome == r["outcome"]
        assert log.info.trial == int(r["trial"]) and log.info.seed == int(r["seed"])
        assert len(log.steps) == len(log.heel_strikes) == int(r["steps"])
        assert len(log.states) > 500 and len(log.commands) > 500
        assert {f.direction for f in log.frames} == {"tx", "rx"}
        kinds = [e.kind for e in log.events]
        assert kinds[:2] == ["arm", "launch"] and kinds[-2:] == ["link", r["outcome"]]
        assert log.commands[-1].mode == "HOLD"  # the walk is over: the legs are held
        link = log.events[-2].detail  # the command stream's jitter, logged with the trial
        assert "commands, period 1.0000 ms" in link and "rejected frames: none" in link
        assert link.endswith("last command HOLD")
    meta = load_session(d).meta
    assert meta["protocol"]["name"] == "runner-test" and len(meta["plan"]) == 4
    # a file the runner wrote passes Rerun's MCAP check: every channel ok, no problem
    rerun = Path(sys.executable).parent / "rerun"
    out = subprocess.run(
        [str(rerun), "mcap", "check", str(d / got[0]["mcap"])],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and "PROBLEM" not in out.stdout, out.stdout + out.stderr
    assert sum(line.split()[:1] == ["ok"] for line in out.stdout.splitlines()) == 6


def mcap_log_times(path: Path) -> list[int]:
    """Every message's log time (ns), in the order the file holds them."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]


def test_one_session_clock_across_trials(tmp_path: Path) -> None:
    """Each virtual trial's own clock starts at 0; the records are on the session clock:
    every trial's times come after the previous trial's, and trials.csv says where each
    started."""
    d, _ = run_session(tmp_path)
    got = rows(d)
    spans = []
    for r in got:
        times = mcap_log_times(d / r["mcap"])
        log = read_trial(d / r["mcap"])
        assert log.result.t_start_s == float(r["t_start_s"])
        assert min(times) >= float(r["t_start_s"]) * 1e9 - 1
        # per channel, time never goes back within a trial
        for series in (log.states, log.commands, log.events, log.frames):
            t = [x.t_host_s for x in series]
            assert t == sorted(t)
        spans.append((min(times), max(times)))
    for (_, end), (start, _) in zip(spans, spans[1:], strict=False):
        assert start > end
    starts = [float(r["t_start_s"]) for r in got]
    assert starts[0] == 0.0 and starts == sorted(starts)


def test_walking_trial_steps_match_the_heel_strikes(tmp_path: Path) -> None:
    d, _ = run_session(tmp_path)
    log = read_trial(d / "trials/0001.mcap")
    periods = [s.period_s for s in log.steps[1:]]
    assert all(0.42 < p < 0.55 for p in periods), periods
    strides = [s.stride_m for s in log.steps[1:]]
    assert all(0.40 < s < 0.50 for s in strides), strides  # the model's steady step: 0.435 m
    assert abs(log.result.distance_m - sum(s.stride_m for s in log.steps)) < 1e-6


FAULTY = PROTOCOL.replace("repetitions: 2", "repetitions: 1").replace(
    "virtual: {", "retry_aborted: 1\nfaults: {silent_at_s: 0.4}\nvirtual: {"
)


def test_rig_fault_aborts_and_the_trial_is_repeated(tmp_path: Path) -> None:
    d, summary = run_session(tmp_path, FAULTY)
    got = rows(d)
    assert [(r["trial"], r["attempt"]) for r in got] == [("1", "1"), ("1", "2"), ("2", "1"),
                                                         ("2", "2")]  # fmt: skip
    assert all(r["outcome"] == "abort" and r["reason"] == "board_silent" for r in got)
    assert got[0]["seed"] != got[1]["seed"]  # a repeat draws a new launch
    assert got[1]["mcap"] == "trials/0001-2.mcap"
    assert summary.tally.as_dict() == {"walks": (0, 0), "falls": (0, 0)}  # aborts are not walks


# --- the command line: validation, Ctrl-C, kill -9 and resume ------------------------

RESUMABLE = PROTOCOL.replace("repetitions: 2", "repetitions: 3").replace(
    "spread: none", "spread: nominal"
)


def rig(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rig.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def wait_for_file(path: Path, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def outcomes(d: Path) -> dict[str, tuple]:
    """Per planned trial, the finished (non-operator) attempt's outcome, steps and seed."""
    return {
        r["trial"]: (r["outcome"], r["reason"], r["steps"], r["seed"], r["distance_m"])
        for r in rows(d)
        if r["reason"] != "operator"
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("reference")
    (tmp / "p.yaml").write_text(RESUMABLE)
    p = rig("run", str(tmp / "p.yaml"), "--out", str(tmp / "logs"))
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    return outcomes(Path(out.strip()))


def start_session(tmp_path: Path, until: str) -> tuple[subprocess.Popen, Path]:
    """``rig run`` of RESUMABLE, returned once the session has started file ``until``."""
    (tmp_path / "p.yaml").write_text(RESUMABLE)
    out = tmp_path / "logs"
    p = rig("run", str(tmp_path / "p.yaml"), "--out", str(out))
    wait_for_file(out, p)
    (d,) = list(out.iterdir())
    wait_for_file(d / until, p)
    return p, d


def test_bad_protocol_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(PROTOCOL.replace("repetitions: 2", "repetitions: 0"))
    p = rig("run", str(bad), "--out", str(tmp_path / "logs"))
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2
    assert "bad.yaml:" in err and "repetitions" in err
    assert not (tmp_path / "logs").exists()


def test_ctrl_c_records_the_trial_as_operator_abort_then_resume_completes(
    tmp_path: Path, reference: dict
) -> None:
    p, d = start_session(tmp_path, until="trials/0003.mcap")
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "resume" in err
    got = rows(d)
    assert got[-1]["outcome"] == "abort" and got[-1]["reason"] == "operator"
    assert read_trial(d / got[-1]["mcap"]).result is not None  # the file was finished
    r = rig("run", "--resume", str(d))
    _, err = r.communicate(timeout=300)
    assert r.returncode == 0, err
    assert outcomes(d) == reference  # exactly the trials an uninterrupted session has
    # the resumed trials go on from the session clock where the first run left it
    starts = [float(r["t_start_s"]) for r in rows(d)]
    assert starts == sorted(starts) and len(set(starts)) == len(starts)


def test_kill_9_loses_only_the_running_trial_and_resume_replays_it(
    tmp_path: Path, reference: dict
) -> None:
    p, d = start_session(tmp_path, until="trials/0004.mcap")
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    before = rows(d)
    assert [r["trial"] for r in before] == ["1", "2", "3"]
    partial = read_trial(d / "trials/0004.mcap")  # what the killed trial had written
    assert partial.result is None
    r = rig("run", "--resume", str(d))
    _, err = r.communicate(timeout=300)
    assert r.returncode == 0, err
    after = rows(d)
    assert [r["trial"] for r in after] == [str(k) for k in range(1, 7)]  # none twice, none lost
    assert (d / "trials/0004.killed.mcap").exists()
    assert outcomes(d) == reference


# --- the same run over the slcan pseudo-terminal backend ----------------------------

SLCAN_PROTOCOL = PROTOCOL.replace("repetitions: 2", "repetitions: 1").replace(
    "    - {m_c: 1.0, l_6: 0.3, label: falls}\n", ""
)


def test_the_same_run_over_the_slcan_backend(tmp_path: Path) -> None:
    """rig run against ``rig virtual-board --slcan`` in real time, via python-can's slcan.

    Real time on a shared machine: a stall can trip the walk (a fall), and the limits are
    relaxed to seconds so it never trips the link; what is asserted is what the link
    guarantees: the trial ends in an explicit walking outcome and the recording agrees
    with its row."""
    from tests.drivers.test_slcan import RELAXED_BOARD, virtual_board

    (tmp_path / "p.yaml").write_text(SLCAN_PROTOCOL)
    board_args = ["--preset", "model2", "--launch-spread", "none", "--seed", "3", *RELAXED_BOARD]
    with virtual_board(tmp_path, *board_args) as (_, pty):
        p = rig(
            "run", str(tmp_path / "p.yaml"), "--backend", "slcan", "--channel", pty, "--yes",
            "--out", str(tmp_path / "logs"), "--silence-ms", "2000",
        )  # fmt: skip
        out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    d = Path(out.strip())
    (row,) = rows(d)
    assert row["outcome"] in ("success", "fall"), row
    log = read_trial(d / row["mcap"])
    assert len(log.heel_strikes) == len(log.steps) == int(row["steps"])
    assert [s.index for s in log.steps] == list(range(len(log.steps)))
    assert all(a.leg != b.leg for a, b in zip(log.steps, log.steps[1:], strict=False))
    assert len(log.states) > 300 and {f.direction for f in log.frames} == {"tx", "rx"}
    assert log.events[-1].kind == row["outcome"] and log.commands[-1].mode == "HOLD"
    assert load_session(d).meta["backend"] == "slcan"


class _CtrlC:
    """A dashboard stand-in that presses Ctrl-C twice at the third step of the first trial."""

    def __init__(self, runner_box: list) -> None:
        self.box = runner_box
        self.steps = 0

    def step(self, step) -> None:
        self.steps += 1
        if self.steps == 3:
            sigint = self.box[0].sigint
            sigint._handle(signal.SIGINT, None)
            sigint._handle(signal.SIGINT, None)

    def __getattr__(self, name):
        return lambda *a, **k: None


def test_second_ctrl_c_e_stops_the_board(tmp_path: Path) -> None:
    from rig.backends import VirtualBackend as Virtual

    protocol = parse_protocol(PROTOCOL, file="test.yaml")
    estops: list[str] = []

    class Watching(Virtual):
        def close_trial(self, link) -> None:
            estops.append(link.lockstep.board.state.name)
            super().close_trial(link)

    box: list = []
    runner = SessionRunner(
        protocol,
        Watching(protocol),
        tmp_path / "s",
        operator=Operator(auto=True),
        dashboard=_CtrlC(box),  # type: ignore[arg-type]
        software_version="test",
    )
    box.append(runner)
    summary = runner.run()
    assert summary.interrupted
    (row,) = rows(tmp_path / "s")
    assert (row["outcome"], row["reason"]) == ("abort", "operator")
    kinds = [e.kind for e in read_trial(tmp_path / "s" / row["mcap"]).events]
    assert "estop" in kinds
    assert estops == ["ESTOP"]  # the board latched it


# --- a full disk -----------------------------------------------------------------------

LONG_WALKS = (
    PROTOCOL.replace("max_steps: 5", "max_steps: 60")
    .replace("track_length_m: 4.0", "track_length_m: 100.0")
    .replace("    - {m_c: 1.0, l_6: 0.3, label: falls}\n", "")
)


def test_a_disk_that_fills_mid_trial_ends_it_held_and_stops_the_session(tmp_path, small_disk):
    """A 5 MiB disk: the first trial starts (4 MiB free is enough to start), fills it
    while walking, and ends as abort/host_error with the legs held; its row and file are
    kept; the next trial does not start: one line, exit 1, nothing lost."""
    disk = small_disk("5m")
    (tmp_path / "p.yaml").write_text(LONG_WALKS)
    p = rig("run", str(tmp_path / "p.yaml"), "--out", str(disk))
    out, err = p.communicate(timeout=300)
    assert p.returncode == 1, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "MiB free on its disk" in last and "rig run --resume" in last, last
    (d,) = list(disk.iterdir())
    (row,) = rows(d)
    assert row["outcome"] == "abort" and row["reason"] == "host_error", row
    assert "recording stopped: the disk is nearly full" in row["detail"]
    log = read_trial(d / row["mcap"])
    assert log.result is not None and log.result.reason == "host_error"  # the file finished
    # the high-rate records stopped with the disk; how the trial ended is still there
    kinds = [e.kind for e in log.events]
    assert kinds[-2:] == ["link", "abort"]
    assert log.events[-2].detail.endswith("last command HOLD")  # held, not walking on


def test_a_disk_too_full_to_start_is_one_line_before_anything_runs(tmp_path, small_disk):
    disk = small_disk("1m")
    (tmp_path / "p.yaml").write_text(LONG_WALKS)
    p = rig("run", str(tmp_path / "p.yaml"), "--out", str(disk))
    out, err = p.communicate(timeout=300)
    assert p.returncode == 1 and "Traceback" not in err, err
    assert "MiB free on its disk" in err.strip().splitlines()[-1]
    (d,) = list(disk.iterdir())
    assert rows(d) == [] and not list((d / "trials").iterdir())
