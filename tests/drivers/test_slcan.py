"""The out-of-process virtual robot over slcan, end to end on a real pseudo-terminal.

``rig virtual-board --slcan`` runs as a subprocess; the host side is python-can's own
``slcan`` interface (pyserial on the pty), ``BoardClient`` and the gait controller,
exactly as with a USB-CAN adapter. Unit tests of the board side of the link speak raw
slcan on the pty, to check what python-can never sends (garbage, partial lines).

Timing: a shared CI virtual machine stalls whole processes for tens of milliseconds
now and then (hundreds when it is busy), which the board's 20 ms command watchdog and
the host's 50 ms silence rule would rightly call faults. These tests check the link,
not those rules (the lockstep tests do, deterministically), so they run with the
timeouts relaxed to seconds, and assert what the link guarantees (frames, counters,
states, clean exits), never how fast the machine runs. The walk itself runs in real
time, so it is asserted only when both processes kept to their schedule.
"""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from itertools import pairwise
from pathlib import Path

import can
import pytest

from drivers.board_client import BoardClient, HeelStrikeEvent
from drivers.clock import RealClock
from drivers.codec import BoardStateCode, RejectReason, default_codec
from drivers.virtual.realtime import RESYNC_S, run_realtime
from drivers.virtual.serve import VirtualBoardOptions, read_first_line, run_virtual_board
from drivers.virtual.slcan import PtySlcanPort, SlcanBoardBus
from rig.controller import GaitController
from sim_model.params import MODEL2

READY_TIMEOUT_S = 180.0
"""A fresh checkout compiles the model before the board says it is ready."""
RELAXED_BOARD = ["--realism", "watchdog_s=2.0"]
RELAXED_HOST = dict(silence_timeout_s=2.0, heartbeat_timeout_s=6.0, confirm_timeout_s=4.0)
KEPT_UP_S = 0.015
"""A process whose worst lateness stayed under this kept to real time (the board's
watchdog is 20 ms): then the walk must work."""
ROOT = Path(__file__).resolve().parents[2]


# --- the subprocess --------------------------------------------------------------------


@contextmanager
def virtual_board(tmp_path: Path, *args: str):
    """``rig virtual-board --slcan ARGS`` running; yields (process, pty path). Always reaped."""
    err = (tmp_path / "board.stderr").open("wb")
    cmd = [sys.executable, "-m", "rig.cli", "virtual-board", "--slcan", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, cwd=ROOT)
    try:
        line = read_first_line(proc, READY_TIMEOUT_S)
        m = re.fullmatch(r"slcan: (/dev/pts/\d+)", line)
        assert m, f"first line {line!r}; stderr: {_stderr(tmp_path)}"
        yield proc, m.group(1)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()
        err.close()


def _stderr(tmp_path: Path) -> str:
    return (tmp_path / "board.stderr").read_text(errors="replace")[-2000:]


def stop_board(proc: subprocess.Popen, sig: int, tmp_path: Path) -> dict[str, str]:
    """Signal the board, expect exit 0 within 3 s; returns its summary line's fields."""
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=3.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the board did not exit within 3 s of {signal.Signals(sig).name}")
    assert proc.returncode == 0, _stderr(tmp_path)
    lines = out.decode().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("summary: "), lines
    return dict(re.findall(r"(\w+)=(\S+)", lines[0]))


@contextmanager
def host(path: str, **client_kw):
    """A BoardClient on the bus ``rig run --backend slcan --channel PATH`` opens: python-can's
    slcan interface with the rig's host-side fixes (``rig.backends.SlcanBus``). python-can's
    own counts a write that took longer than its timeout while the thread waited for the
    GIL as failed: on a loaded machine that faulted this test's walk with a bus_error."""
    from rig.backends import open_bus

    default_codec()  # load the DBC before the board's frames start to pile up
    bus = open_bus("slcan", path, 1_000_000)
    client = BoardClient(bus, RealClock(), stroke_m=(MODEL2.l_2min_m, MODEL2.l_2max_m), **client_kw)
    try:
        yield client
    finally:
        client.close()
        bus.shutdown()


# --- end to end ------------------------------------------------------------------------


def test_a_walk_over_slcan_and_a_clean_stop_on_sigterm(tmp_path):
    args = ["--preset", "model2", "--launch-spread", "none", "--seed", "3", *RELAXED_BOARD]
    S = BoardStateCode
    with virtual_board(tmp_path, *args) as (proc, path):
        ctl = GaitController(MODEL2)
        strikes: list[tuple[HeelStrikeEvent, bool]] = []

        def on_strike(ev: HeelStrikeEvent) -> None:
            strikes.append((ev, ctl.on_heel_strike(ev).accepted))

        with host(path, source=ctl.setpoint, on_heel_strike=on_strike, **RELAXED_HOST) as c:
            c.connect(timeout_s=10.0)
            assert c.wait_for(lambda: c.board_in(S.IDLE), 10.0), c.heartbeat
            c.arm()
            assert c.wait_for(lambda: c.board_in(S.ARMED), 10.0), c.heartbeat
            ctl.launch(c.clock.now())
            assert c.wait_for(lambda: c.board_in(S.TRACKING), 10.0), c.heartbeat
            accepted = lambda: [ev for ev, ok in strikes if ok]  # noqa: E731
            c.wait_for(lambda: len(accepted()) >= 6 or c.fault is not None, 20.0)
            assert c.fault is None, c.fault
            c.disarm()
            assert c.wait_for(lambda: c.board_in(S.IDLE), 10.0), c.heartbeat
            host_late_s = c.jitter().max_s
            rejected = dict(c.decoder.stats)
            received = dict(c.decoder.accepted)
        summary = stop_board(proc, signal.SIGTERM, tmp_path)
    assert summary["stopped_by"] == "SIGTERM"
    assert summary["garbage"] == "0" and summary["rejected"] == "0"
    assert int(summary["received"]) > 1000 and int(summary["sent"]) > 1000
    # nothing corrupted on the way; a skipped counter only where the board dropped a frame
    # the host had no time to read
    assert set(rejected) <= {RejectReason.COUNTER_SKIP}, rejected
    assert sum(rejected.values()) <= int(summary["unheard"])
    assert received["HEARTBEAT"] > 0 and received["BOARD_STATE"] > 500
    # every strike the board reported was seen; the controller took the swing foot's
    assert received.get("HEEL_STRIKE", 0) == len(strikes)
    feet = [ev.foot for ev in accepted()]
    assert feet == [2, 1] * (len(feet) // 2) + [2] * (len(feet) % 2)
    board_late_s = int(summary["late_max_us"]) * 1e-6
    if max(board_late_s, host_late_s) < KEPT_UP_S and summary["resyncs"] == "0":
        # both kept to real time: the walk is the model's
        assert len(feet) >= 6, f"{len(feet)} steps"
        periods = [b.t_board_s - a.t_board_s for a, b in pairwise(accepted())]
        assert all(0.4 <= p <= 0.6 for p in periods), periods
    else:
        warnings.warn(
            f"the machine stalled (board {board_late_s * 1e3:.0f} ms, host "
            f"{host_late_s * 1e3:.0f} ms late at worst): the walk was not judged",
            stacklevel=1,
        )


def test_sigint_exits_cleanly_and_a_host_can_reconnect(tmp_path):
    with virtual_board(tmp_path, "--seed", "1") as (proc, path):
        boot_ids = []
        for _ in range(2):
            with host(path, **RELAXED_HOST) as c:
                boot_ids.append(c.connect(timeout_s=10.0).boot_id)
        summary = stop_board(proc, signal.SIGINT, tmp_path)
    assert boot_ids[0] == boot_ids[1]  # the same board, still running
    # a simulation says so, with its tolerant watchdog, and the command to connect
    ready = _stderr(tmp_path)
    assert "a simulation on a host that is not real-time: command watchdog 250 ms" in ready
    assert f"rig run PROTOCOL --backend slcan --channel {path}" in ready
    assert summary["stopped_by"] == "SIGINT"
    # the board sees the second host as a new connection only if it read the first one's
    # close before the reopen (a stalled board may not): either way the host reconnected
    assert summary["connects"] in ("1", "2")


def test_injected_drops_show_as_counter_skips_on_the_host(tmp_path):
    with virtual_board(tmp_path, "--inject", "drop=0.05", "--seed", "2") as (proc, path):
        with host(path, **RELAXED_HOST) as c:
            c.connect(timeout_s=10.0)
            skipped = lambda: c.decoder.stats[RejectReason.COUNTER_SKIP]  # noqa: E731
            # 5 % of ~1100 frames/s dropped: skips come at once on any machine
            assert c.wait_for(lambda: skipped() > 10, 30.0), dict(c.decoder.stats)
            assert set(c.decoder.stats) == {RejectReason.COUNTER_SKIP}, dict(c.decoder.stats)
            host_skips = skipped()
        summary = stop_board(proc, signal.SIGTERM, tmp_path)
    # every skip the host saw is a frame the board dropped (by the fault, or unread)
    assert int(summary["fault_dropped"]) > 10
    assert host_skips <= int(summary["fault_dropped"]) + int(summary["unheard"])


# --- bad options: refused before the board starts ----------------------------------------


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(inject=("drop=2",)), "drop=2.0 is a probability"),
        (dict(inject=("drop=0.1,nonsense=1",)), "--inject: unknown setting 'nonsense'"),
        (dict(realism=("watchdog=1",)), "--realism: unknown setting 'watchdog'"),
        (dict(realism=("watchdog_s",)), "--realism item 'watchdog_s' needs the form name=value"),
        (dict(launch_spread="huge"), "launch spread 'huge': choose from none"),
    ],
)
def test_bad_options_are_one_line_value_errors_before_anything_starts(
    monkeypatch, options, message
):
    import drivers.virtual.realtime as realtime

    def no_warm_up(*args, **kwargs):
        raise AssertionError("warmed up with bad options")

    monkeypatch.setattr(realtime, "warm_up", no_warm_up)
    with pytest.raises(ValueError) as e:
        run_virtual_board(VirtualBoardOptions(MODEL2, **options))
    assert message in str(e.value) and "\n" not in str(e.value)


# --- the board side of the link, raw ------------------------------------------------------


@contextmanager
def raw_link():
    """The board's bus on a new pty, and a raw host fd on its slave side."""
    port = PtySlcanPort()
    bus = SlcanBoardBus(port)
    fd = os.open(port.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        yield bus, fd
    finally:
        os.close(fd)
        bus.shutdown()


def _host_write(bus: SlcanBoardBus, fd: int, data: bytes) -> bytes:
    """Write ``data`` as the host, let the board read it, return what the board answered.

    Waits on the file descriptors (select), not on the clock: the board's side becomes
    readable when the bytes are there; an answer, if any, is back within the timeout."""
    os.write(fd, data)
    assert bus.port.wait_readable(1.0), "the board never saw the bytes"
    bus.poll()
    answer = b""
    while select.select([fd], [], [], 0.05)[0]:
        try:
            answer += os.read(fd, 4096)
        except BlockingIOError:
            break
    return answer


def test_raw_commands_frames_and_garbage():
    with raw_link() as (bus, fd):
        assert _host_write(bus, fd, b"C\rS8\r\rV\rN\r") == b"\r\rV1013\rNWB01\r"
        assert _host_write(bus, fd, b"t1231AA\r") == b"\a"  # channel closed
        assert bus.stats.rx_closed == 1
        assert _host_write(bus, fd, b"O\r") == b"\r"
        # one frame in three pieces, a garbage line, a bad frame, then a good frame
        assert _host_write(bus, fd, b"t12") == b""
        assert _host_write(bus, fd, b"38112233") == b""
        assert _host_write(bus, fd, b"4455667788\rhello\rt1232AA\rT000001231BB\r") == b"\a\a"
        msgs = [bus.recv(0.0), bus.recv(0.0), bus.recv(0.0)]
        assert msgs[2] is None
        assert msgs[0].arbitration_id == 0x123 and msgs[0].data.hex() == "1122334455667788"
        assert msgs[1].is_extended_id and msgs[1].arbitration_id == 0x123
        assert bus.stats.garbage == 2 and bus.stats.rx_frames == 2
        assert _host_write(bus, fd, b"\xff\xfe\r" + b"x" * 100) == b"\a\a"
        assert bus.stats.garbage == 4
        bus.send(can.Message(arbitration_id=0x7A, data=b"\x01\x02", is_extended_id=False))
        assert select.select([fd], [], [], 1.0)[0]
        assert os.read(fd, 100) == b"t07A20102\r"
        assert bus.tx_by_id == {0x7A: 1}


def test_wrong_bitrate_hears_nothing():
    with raw_link() as (bus, fd):
        assert _host_write(bus, fd, b"S6\rO\rt1231AA\r") == b"\r\r"
        assert bus.recv(0.0) is None
        bus.send(can.Message(arbitration_id=0x7A, data=b"\x01", is_extended_id=False))
        assert bus.stats.tx_dropped == 1


def test_host_closing_the_port_is_a_disconnect_and_a_new_host_is_accepted():
    port = PtySlcanPort()
    bus = SlcanBoardBus(port)
    try:
        assert bus.recv(0.0) is None and not bus.connected  # nobody there yet: no error
        for n in (1, 2):
            fd = os.open(port.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            try:
                assert _host_write(bus, fd, b"O\r") == b"\r"
                assert bus.connected and bus.is_open and bus.stats.connects == n
            finally:
                os.close(fd)
            t0 = time.monotonic()
            assert bus.recv(0.05) is None  # sleeps, not spins, while nobody is there
            assert time.monotonic() - t0 >= 0.04
            assert not bus.connected and bus.stats.disconnects == n
            bus.send(can.Message(arbitration_id=0x7A, data=b"\x01", is_extended_id=False))
            assert bus.stats.tx_dropped == n
    finally:
        bus.shutdown()


# --- real time -----------------------------------------------------------------------------


class _Recorder:
    def __init__(self) -> None:
        self.t: list[float] = []

    def tick(self, t: float) -> None:
        self.t.append(t)


def test_run_realtime_ticks_on_real_time():
    rec, stop = _Recorder(), threading.Event()
    timer = threading.Timer(0.3, stop.set)
    timer.start()
    stats = run_realtime(rec, stop, 0.001)
    timer.join()
    assert rec.t[0] == 0.0 and all(b > a for a, b in pairwise(rec.t))
    # a stalled machine loses ticks (only by resynchronising), never gains them
    assert stats.ticks <= stats.wall_s / 0.001 + 2
    if stats.resyncs == 0:
        assert stats.ticks >= (stats.wall_s - RESYNC_S) / 0.001
    assert stats.late_p50_s <= stats.late_p99_s <= stats.late_max_s


def test_run_realtime_resynchronises_when_far_behind():
    now = [0.0]
    stop = threading.Event()

    def sleep(dt: float) -> None:
        now[0] += dt

    class Stalling(_Recorder):
        def tick(self, t: float) -> None:
            super().tick(t)
            now[0] += 0.0001 if len(self.t) != 5 else 0.5  # the 5th tick stalls for 0.5 s
            if len(self.t) >= 20:
                stop.set()

    rec = Stalling()
    stats = run_realtime(rec, stop, 0.001, clock=lambda: now[0], sleep=sleep)
    assert stats.resyncs == 1 and stats.ticks == 20
    assert stats.late_max_s < RESYNC_S
    assert rec.t[5] == pytest.approx(0.504)  # back on real time, not catching up 500 ticks
