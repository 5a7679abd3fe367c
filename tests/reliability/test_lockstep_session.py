"""Session-level timing on the lockstep virtual robot, where the test owns the clock.

``tests/drivers/test_lockstep.py`` checks each safety rule on a bare BoardClient; these
check what the session makes of it: ``SessionRunner`` on ``VirtualBackend`` with a
protocol ``faults:`` section, the board and the host at the design's limits (20 ms
command watchdog, 50 ms silence, 150 ms without HEARTBEAT), and what the trial's MCAP
and trials.csv then say. Every time here is simulated, in whole 1 ms ticks, so the
assertions are exact: the recorded commands switch to HOLD at the very tick the host
notices, and the abort event follows within 50 ms; the board holds 20 ms after the last
valid command it got.
"""

from __future__ import annotations

import collections
import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from drivers.codec import BoardStateCode, FrameDecoder, Heartbeat
from rig.backends import VirtualBackend
from rig.live import LiveDashboard, SinkSpec
from rig.operator import Operator
from rig.protocol import parse_protocol
from rig.records import TrialLog
from rig.runner import SessionRunner
from rig.trialfile import read_trial

TICK = 1e-3
EPS = 1e-9
FAULT_AT_S = 0.6
"""After the launch (about 0.05 s after ARM) and before the first heel strike (~0.5 s
after it): mid-swing of the first step."""

PROTOCOL = """
name: lockstep-session
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 2, track_length_m: 6.0, step_timeout_s: 1.0, max_steps: 3}
conditions:
  list:
    - {m_c: 0.05, l_6: 0.17, label: walks}
repetitions: {repetitions}
order: sequential
seed: 5
retry_aborted: 1
launch: {spread: none}
"""


@dataclass
class BoardProbe:
    """Registered on the lockstep clock after the board and the host: what the board
    did each tick (state, when it last took a valid HOST_CMD, whether it holds)."""

    board: object
    ticks: list[tuple[float, BoardStateCode, float, float]] = field(default_factory=list)
    """(link time, state, when it last took a valid HOST_CMD, its own uptime)."""

    def tick(self, t: float) -> None:
        b = self.board
        self.ticks.append((t, b.state, b._last_cmd_t, b.uptime_s(t)))


class ProbedBackend(VirtualBackend):
    def __init__(self, protocol) -> None:
        super().__init__(protocol)
        self.probes: list[BoardProbe] = []

    def open_trial(self, params, seed):
        link = super().open_trial(params, seed)
        probe = BoardProbe(link.lockstep.board)
        link.clock.register(probe)
        self.probes.append(probe)
        return link


@dataclass
class Session:
    dir: Path
    summary: object
    rows: list[dict[str, str]]
    logs: list[TrialLog]
    probes: list[BoardProbe]


def run(tmp_path: Path, faults: str, repetitions: int = 1) -> Session:
    text = PROTOCOL.replace("{repetitions}", str(repetitions)) + f"faults: {{{faults}}}\n"
    protocol = parse_protocol(text, file="test.yaml")
    backend = ProbedBackend(protocol)
    d = tmp_path / "session"
    runner = SessionRunner(
        protocol,
        backend,
        d,
        operator=Operator(auto=True),
        dashboard=LiveDashboard(SinkSpec.off()),
        software_version="test",
    )
    summary = runner.run()
    with open(d / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    logs = [read_trial(d / r["mcap"]) for r in rows]
    return Session(d, summary, rows, logs, backend.probes)


def switch_to_hold(log: TrialLog) -> tuple[float, float]:
    """(last TRACK command, first HOLD after it) on the session clock; every command
    after that HOLD is a HOLD."""
    modes = [(c.t_host_s, c.mode) for c in log.commands]
    last = max(i for i, (_, m) in enumerate(modes) if m == "TRACK")
    after = modes[last + 1 :]
    assert after, "the trial ended still tracking"
    assert {m for _, m in after} == {"HOLD"}, collections.Counter(m for _, m in after)
    return modes[last][0], after[0][0]


def abort_event(log: TrialLog):
    (ev,) = [e for e in log.events if e.kind == "abort"]
    return ev


def valid_rx(log: TrialLog, fid: int | None = None) -> list[float]:
    return [
        f.t_host_s
        for f in log.frames
        if f.direction == "rx" and f.status == "ok" and (fid is None or f.arbitration_id == fid)
    ]


def every_attempt_aborted(s: Session, reason: str) -> None:
    """Each attempt met the fault (a fresh virtual robot per attempt, same plan) and was
    repeated once; the session ran to its end and says that nothing walked."""
    assert [(r["trial"], r["attempt"]) for r in s.rows] == [("1", "1"), ("1", "2")]
    assert {(r["outcome"], r["reason"]) for r in s.rows} == {("abort", reason)}
    assert s.summary.all_aborted().startswith(f"2 of 2 attempts aborted: {reason} x2")
    for r, log in zip(s.rows, s.logs, strict=True):
        assert (log.result.outcome, log.result.reason) == (r["outcome"], r["reason"])
        assert [e.kind for e in log.events][:2] == ["arm", "launch"]  # it was walking


def test_silent_board_host_holds_at_the_tick_it_notices(tmp_path: Path) -> None:
    s = run(tmp_path, f"silent_at_s: {FAULT_AT_S}")
    every_attempt_aborted(s, "board_silent")
    for log in s.logs:
        last_rx = valid_rx(log)[-1]
        last_track, hold = switch_to_hold(log)
        # noticed at the first command period past 50 ms of silence, and that very
        # command is a HOLD
        assert 0.050 - EPS <= hold - last_rx <= 0.051 + EPS
        assert hold - last_track == pytest.approx(TICK, abs=EPS)
        ev = abort_event(log)
        assert 0 <= ev.t_host_s - hold <= 0.050
        assert re.fullmatch(r"no valid board frame for 5[01] ms", ev.detail)


def test_bus_off_board_holds_20_ms_after_its_last_command_host_50_ms_after_silence(
    tmp_path: Path,
) -> None:
    s = run(tmp_path, f"bus_off_at_s: {FAULT_AT_S}")
    every_attempt_aborted(s, "board_silent")
    for log, probe in zip(s.logs, s.probes, strict=True):
        # the board: CMD_TIMEOUT and HOLD at the first tick past 20 ms without a command
        faulted = [(t, last) for t, state, last, _ in probe.ticks if state == BoardStateCode.FAULT]
        t_fault, last_cmd = faulted[0]
        assert 0.020 - EPS <= t_fault - last_cmd <= 0.021 + EPS
        assert all(last == last_cmd for _, last in faulted)  # nothing valid since
        # the host: HOLD at the tick its 50 ms of silence ran out
        last_rx = valid_rx(log)[-1]
        _, hold = switch_to_hold(log)
        assert 0.050 - EPS <= hold - last_rx <= 0.051 + EPS
        assert 0 <= abort_event(log).t_host_s - hold <= 0.050


def test_lost_heartbeat_host_holds_150_ms_after_the_last_one(tmp_path: Path) -> None:
    s = run(tmp_path, f"heartbeat_loss_at_s: {FAULT_AT_S}")
    every_attempt_aborted(s, "heartbeat_lost")
    for log in s.logs:
        last_hb = valid_rx(log, fid=0x030)[-1]
        assert valid_rx(log)[-1] > last_hb + 0.150  # the other frames kept coming
        _, hold = switch_to_hold(log)
        assert 0.150 - EPS <= hold - last_hb <= 0.151 + EPS
        assert 0 <= abort_event(log).t_host_s - hold <= 0.050


def _heartbeats(log: TrialLog) -> list[tuple[float, Heartbeat]]:
    out = []
    for f in log.frames:
        if f.direction == "rx" and f.arbitration_id == 0x030 and f.status == "ok":
            d = FrameDecoder()
            out.append((f.t_host_s, d.decode(f.arbitration_id, f.data).value))
    return out


def test_reboot_host_holds_at_the_first_heartbeat_of_the_new_board(tmp_path: Path) -> None:
    s = run(tmp_path, f"reset_at_s: {FAULT_AT_S}")
    every_attempt_aborted(s, "board_rebooted")
    for log in s.logs:
        hbs = _heartbeats(log)
        first_boot = hbs[0][1].boot_id
        new = [t for t, hb in hbs if hb.boot_id != first_boot or hb.state == BoardStateCode.BOOT]
        _, hold = switch_to_hold(log)
        assert hold == pytest.approx(new[0], abs=EPS)  # the same tick it arrived
        assert 0 <= abort_event(log).t_host_s - hold <= 0.050


def test_board_fault_host_holds_at_the_first_heartbeat_that_says_so(tmp_path: Path) -> None:
    s = run(tmp_path, f"fault_at_s: {FAULT_AT_S}")
    every_attempt_aborted(s, "board_fault")
    for log, probe in zip(s.logs, s.probes, strict=True):
        # on the board's own clock: the first HEARTBEAT after the latch says FAULT
        latched = next(up for _, state, _, up in probe.ticks if state == BoardStateCode.FAULT)
        said, hb = next((t, hb) for t, hb in _heartbeats(log) if hb.state == BoardStateCode.FAULT)
        assert 0 <= hb.uptime_ms * 1e-3 - latched <= 0.050 + 0.001
        _, hold = switch_to_hold(log)
        assert hold == pytest.approx(said, abs=EPS)
        assert "OVERCURRENT" in abort_event(log).detail


def test_lossy_link_trials_walk_and_rejections_are_recorded_as_counted(tmp_path: Path) -> None:
    """Frames dropped, corrupted and duplicated both ways (1 % each): nothing aborts, and
    each trial's link event counts exactly the rejected frames its MCAP holds."""
    s = run(tmp_path, "drop: 0.01, corrupt: 0.01, duplicate: 0.01", repetitions=2)
    assert [(r["trial"], r["attempt"]) for r in s.rows] == [("1", "1"), ("2", "1")]
    assert all(r["outcome"] in ("success", "fall") for r in s.rows), s.rows
    for log in s.logs:
        recorded = collections.Counter(
            f.status for f in log.frames if f.direction == "rx" and f.status != "ok"
        )
        (link,) = [e for e in log.events if e.kind == "link"]
        counted = dict(re.findall(r"(\w+) (\d+)", link.detail.split("rejected frames: ")[1]))
        assert {k: int(v) for k, v in counted.items()} == dict(recorded)
        assert {"bad_crc", "counter_skip", "counter_repeat"} <= set(recorded)
        assert log.commands[-1].mode == "HOLD"
