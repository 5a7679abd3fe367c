"""The fake adapter itself: what it answers, relays, and does on cue.

The host is python-can's real slcan interface on the adapter's pty; the board is the
virtual board's own slcan bus (``drivers.virtual.slcan``) on another pty, in this
process, so every frame is seen at both ends. Waits are on conditions, with timeouts.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from contextlib import contextmanager, suppress

import can
import pytest

from drivers.codec import Command, FrameDecoder, HostCtrl, RejectReason, default_codec
from drivers.virtual.slcan import PtySlcanPort, SlcanBoardBus
from tests.reliability.fake_adapter import (
    BOTH,
    TO_BOARD,
    TO_HOST,
    FakeAdapter,
    Traffic,
    decode_value,
)

TIMEOUT_S = 10.0


def until(predicate, timeout_s: float = TIMEOUT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


class Board:
    """The board's end: its slcan bus, polled from the test's thread."""

    def __init__(self) -> None:
        self.port = PtySlcanPort()
        self.bus = SlcanBoardBus(self.port)
        self.got: list[can.Message] = []

    def poll(self) -> list[can.Message]:
        while (msg := self.bus.recv(0.0)) is not None:
            self.got.append(msg)
        return self.got

    def send(self, fid: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))

    def receives(self, n: int) -> bool:
        return until(lambda: len(self.poll()) >= n)


class Host:
    """python-can's slcan interface on the adapter's port, as rig run opens it."""

    def __init__(self, path: str) -> None:
        self.bus = can.Bus(interface="slcan", channel=path, bitrate=1_000_000, sleep_after_open=0)
        self.got: list[can.Message] = []

    def send(self, fid: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False), 0.5)

    def receives(self, n: int, timeout_s: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while len(self.got) < n and time.monotonic() < deadline:
            msg = self.bus.recv(0.05)
            if msg is not None:
                self.got.append(msg)
        return len(self.got) >= n


@contextmanager
def rig(with_board: bool = True, **kw):
    board = Board() if with_board else None
    adapter = FakeAdapter(board.port.path if board else None, **kw).start()
    host = None
    try:
        if board is not None:  # the adapter opened the board's port: C, S8, O
            assert until(lambda: board.bus.poll() or board.bus.is_open), "board never opened"
        host = Host(adapter.path)
        assert until(lambda: adapter.host_open), "the host never opened the channel"
        yield adapter, host, board
    finally:
        if host is not None:
            with suppress(can.CanError):  # a disconnected port cannot be closed cleanly
                host.bus.shutdown()
        adapter.close()
        if board is not None:
            board.bus.shutdown()
    assert adapter.error is None, adapter.error


def raw_host(path: str):
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    return fd


def ask(fd: int, data: bytes, expect: int) -> bytes:
    """Write ``data`` as a host, read until ``expect`` bytes of answer came."""
    os.write(fd, data)
    out = b""
    deadline = time.monotonic() + TIMEOUT_S
    while len(out) < expect and time.monotonic() < deadline:
        if select.select([fd], [], [], 0.05)[0]:
            out += os.read(fd, 4096)
    return out


# --- the adapter, as an adapter -----------------------------------------------------------


def test_it_answers_the_setup_commands_as_a_lawicel_adapter() -> None:
    adapter = FakeAdapter(None).start()
    fd = raw_host(adapter.path)
    try:
        # python-can's opening: close, bitrate, (no data bitrate), open; then queries
        assert ask(fd, b"C\rS8\r\rO\r", 3) == b"\r\r\r"
        assert ask(fd, b"V\rv\rN\rF\r", 20) == b"V1122\rv1122\rNFA01\rF00\r"
        assert ask(fd, b"S6\r", 1) == b"\a"  # no bitrate change while open
        assert ask(fd, b"what\r", 1) == b"\a"
        assert ask(fd, b"C\rt1231AA\r", 2) == b"\r\a"  # a frame on a closed channel
        assert adapter.host_open is False and adapter.host_bitrate == 1_000_000
        fates = [(p.fate, p.fid) for p in adapter.passages(TO_BOARD)]
        assert fates == [("garbage", None), ("closed", 0x123)]
    finally:
        os.close(fd)
        adapter.close()


def test_frames_are_relayed_both_ways_and_logged() -> None:
    with rig() as (adapter, host, board):
        host.send(0x140, bytes(range(8)))
        assert board.receives(1)
        assert (board.got[0].arbitration_id, bytes(board.got[0].data)) == (0x140, bytes(range(8)))
        board.send(0x160, b"\x01\x02\x03")
        assert host.receives(1)
        assert (host.got[0].arbitration_id, bytes(host.got[0].data)) == (0x160, b"\x01\x02\x03")
        log = [(p.direction, p.source, p.fid, p.fate) for p in adapter.log]
        assert log == [(TO_BOARD, "host", 0x140, "relayed"), (TO_HOST, "board", 0x160, "relayed")]


def test_no_board_behind_it_answers_the_host_and_nothing_comes() -> None:
    with rig(with_board=False) as (adapter, host, _):
        host.send(0x140, bytes(8))
        assert not host.receives(1, timeout_s=0.3)
        assert until(lambda: [p.fate for p in adapter.log] == ["relayed"])


# --- faults ---------------------------------------------------------------------------------


def test_drop_the_next_frames_one_way_only() -> None:
    with rig() as (adapter, host, board):
        rule = adapter.drop(TO_BOARD, count=3)
        for i in range(5):
            host.send(0x140, bytes([i] * 8))
        board.send(0x160, b"\x07")
        assert board.receives(2) and host.receives(1)
        assert [m.data[0] for m in board.got] == [3, 4]
        assert rule.hits == 3
        fates = [p.fate for p in adapter.passages(TO_BOARD)]
        assert fates == ["dropped"] * 3 + ["relayed"] * 2


def test_corrupt_gives_the_receiver_a_bad_crc() -> None:
    codec = default_codec()
    fid, data = codec.encode(HostCtrl(Command.ARM, 7), 0)
    with rig() as (adapter, host, board):
        adapter.corrupt(TO_BOARD, count=1)
        host.send(fid, data)
        host.send(fid, codec.encode(HostCtrl(Command.ARM, 7), 1)[1])
        assert board.receives(2)
        dec = FrameDecoder(codec)
        first, second = (dec.decode(m.arbitration_id, bytes(m.data)) for m in board.got)
        assert first.reason == RejectReason.BAD_CRC and len(board.got[0].data) == len(data)
        assert second.value == HostCtrl(Command.ARM, 7)


def test_delay_keeps_the_order() -> None:
    with rig() as (adapter, host, board):
        adapter.delay(0.2, TO_HOST, count=2)
        t0 = time.monotonic()
        for i in range(3):
            board.send(0x160, bytes([i]))
        assert host.receives(3)
        assert [m.data[0] for m in host.got] == [0, 1, 2]  # the third waits behind them
        assert time.monotonic() - t0 >= 0.2


def test_a_growing_delay_starts_at_nothing_and_keeps_the_order() -> None:
    with rig() as (adapter, host, board):
        rule = adapter.delay(0.3, TO_HOST, ramp_s=0.3)
        for i in range(3):
            board.send(0x160, bytes([i]))
        assert host.receives(3)  # at the start of the ramp: hardly delayed
        assert until(lambda: time.monotonic() > rule.start + 0.3)
        t_sent = time.monotonic()
        for i in range(3, 6):
            board.send(0x160, bytes([i]))
        assert host.receives(6)
        assert time.monotonic() - t_sent >= 0.3 - 0.01  # the whole delay by now
        assert [m.data[0] for m in host.got] == list(range(6))


def test_reorder_swaps_consecutive_frames_of_one_id() -> None:
    with rig() as (adapter, host, board):
        adapter.reorder(TO_HOST, ids=[0x160], count=2)
        for i in range(4):
            board.send(0x160, bytes([i]))
        assert host.receives(4)
        assert [m.data[0] for m in host.got] == [1, 0, 2, 3]


def test_duplicate_delivers_twice() -> None:
    with rig() as (adapter, host, board):
        adapter.duplicate(BOTH, count=1)
        host.send(0x140, b"\x05")
        assert board.receives(2)
        assert [bytes(m.data) for m in board.got] == [b"\x05", b"\x05"]


def test_silence_stops_board_to_host_for_a_while() -> None:
    with rig() as (adapter, host, board):
        adapter.silence(0.3)
        board.send(0x160, b"\x01")
        host.send(0x140, b"\x02")
        assert board.receives(1)  # the other way goes on
        assert until(lambda: time.monotonic() > adapter.passages(TO_HOST)[0].t + 0.3)
        board.send(0x160, b"\x03")
        assert host.receives(1)
        assert [bytes(m.data) for m in host.got] == [b"\x03"]


def test_forged_ctrl_follows_the_hosts_counter_and_session() -> None:
    codec = default_codec()
    with rig() as (adapter, host, board):
        fid, data = codec.encode(HostCtrl(Command.ARM, 0xABCD), 9)
        host.send(fid, data)
        assert board.receives(1)
        adapter.forge_ctrl(Command.DISARM)
        assert board.receives(2) and host.receives(1)  # to the board and back to the host
        dec = FrameDecoder(codec)
        assert dec.decode(fid, data).counter == 9
        forged = dec.decode(board.got[1].arbitration_id, bytes(board.got[1].data))
        assert forged.value == HostCtrl(Command.DISARM, 0xABCD) and forged.counter == 10
        assert bytes(host.got[0].data) == bytes(board.got[1].data)


def test_estop_from_another_node_reaches_the_board() -> None:
    with rig() as (adapter, host, board):
        adapter.forge_estop()
        assert board.receives(1)
        assert board.got[0].arbitration_id == 0x010


def test_a_moment_acts_before_its_frame_is_relayed() -> None:
    """The first ARM is itself dropped by an action attached to the first-ARM moment."""
    codec = default_codec()
    with rig() as (adapter, host, board):
        adapter.at(adapter.first_arm, lambda: adapter.drop(TO_BOARD, count=1))
        later = adapter.after(adapter.first_arm, 0.1)
        host.send(*codec.encode(HostCtrl(Command.ARM, 1), 0))
        host.send(*codec.encode(HostCtrl(Command.ARM, 1), 1))
        assert board.receives(1)
        assert FrameDecoder(codec).decode(0x20, bytes(board.got[0].data)).counter == 1
        assert adapter.first_arm.fired and later.wait(TIMEOUT_S)
        assert later.t - adapter.first_arm.t >= 0.1


def test_flood_reaches_the_host_and_overflows_a_host_that_does_not_read() -> None:
    with rig() as (adapter, host, board):
        adapter.flood(4000, 0.5, "random", "host")
        assert until(lambda: adapter.passages(TO_HOST, source="flood").__len__() >= 1000)
        assert until(lambda: any(p.fate == "overflow" for p in adapter.log))
        assert host.receives(50)  # what fitted is there, well-formed
        assert adapter.passages(TO_BOARD) == []  # to the host only


def test_garbage_lines_reach_the_board_as_they_are() -> None:
    with rig() as (adapter, host, board):
        adapter.inject_line(b"hello\rt1600\r", to="board")
        assert until(lambda: board.poll() is not None and board.bus.stats.garbage >= 1)
        assert board.receives(1)
        assert (board.got[0].arbitration_id, len(board.got[0].data)) == (0x160, 0)


def test_disconnect_is_an_io_error_at_the_host() -> None:
    with rig() as (adapter, host, board):
        adapter.disconnect()
        with pytest.raises(can.CanError):
            deadline = time.monotonic() + TIMEOUT_S
            while time.monotonic() < deadline:
                host.bus.recv(0.05)
                host.send(0x140, bytes(8))


def test_stall_stops_and_resumes_the_board_process() -> None:
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])

    def state() -> str:
        with open(f"/proc/{sleeper.pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]

    try:
        with rig(board_pid=sleeper.pid) as (adapter, _, _):
            adapter.stall_board(0.3)
            assert until(lambda: state() == "T")
            assert until(lambda: state() != "T")
    finally:
        sleeper.kill()
        sleeper.wait()


def test_swap_board_puts_another_board_behind_it() -> None:
    other = Board()
    try:
        with rig() as (adapter, host, board):
            adapter.swap_board(other.port.path)
            assert until(lambda: other.bus.poll() or other.bus.is_open)
            other.send(0x030, b"\x09")
            host.send(0x140, b"\x01")
            assert host.receives(1) and other.receives(1)
            assert until(lambda: not board.bus.poll() and not board.bus.connected)
    finally:
        other.bus.shutdown()


def test_a_second_host_takes_bytes_meant_for_the_host() -> None:
    with rig() as (adapter, host, board):
        second = adapter.second_host(0.5, rate_hz=200)
        for i in range(200):
            board.send(0x160, bytes([i % 256] * 8))
        assert second.done.wait(TIMEOUT_S) and second.error is None
        assert second.sent > 10 and second.stolen > 0
        assert board.receives(10)  # its commands reached the board too
        host.receives(200, timeout_s=0.5)
        assert len(host.got) < 200  # and the host lost what it read


def test_traffic_saves_and_loads(tmp_path) -> None:
    with rig() as (adapter, host, board):
        host.send(0x140, bytes(8))
        assert board.receives(1)
        adapter.traffic.save(tmp_path / "t.pickle")
        again = Traffic.load(tmp_path / "t.pickle")
        assert again.log == adapter.log
        assert decode_value(0x140, bytes(8)) is None  # not a valid HOST_CMD (bad CRC)
