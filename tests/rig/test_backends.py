"""Opening the CAN interface: python-can's configuration honoured, clear errors otherwise."""

from __future__ import annotations

import contextlib

import can
import pytest

from rig.backends import BackendError, open_bus


def test_config_backend_uses_python_cans_own_configuration(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-the-environment")
    monkeypatch.chdir(tmp_path)  # no can.ini here
    bus = open_bus("config", None, 1_000_000)
    try:
        assert isinstance(bus, can.interfaces.virtual.VirtualBus)
        assert bus.channel_id == "from-the-environment"
    finally:
        bus.shutdown()


def test_config_file_is_read(monkeypatch, tmp_path) -> None:
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = from-canrc\n")
    monkeypatch.setenv("HOME", str(tmp_path))
    bus = open_bus("config", None, 1_000_000)
    try:
        assert bus.channel_id == "from-canrc"
    finally:
        bus.shutdown()


def test_config_backend_without_a_configuration_says_where_to_put_one(monkeypatch, tmp_path):
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    with pytest.raises(BackendError, match="no python-can configuration.*~/.canrc"):
        open_bus("config", None, 1_000_000)


def test_missing_channel_says_what_to_give() -> None:
    with pytest.raises(BackendError, match="--backend socketcan needs --channel"):
        open_bus("socketcan", None, 1_000_000)


def test_an_interface_that_cannot_open_is_one_clear_line() -> None:
    with pytest.raises(BackendError) as e:
        open_bus("slcan", "/dev/no-such-adapter", 1_000_000)
    msg = str(e.value)
    assert "\n" not in msg and "check the adapter" in msg


def test_backend_errors_carry_their_exit_status() -> None:
    """The command line's fault is a usage error (2); an interface that fails, a failure."""
    from rig.backends import check_backend
    from rig.errors import EXIT_FAILURE, EXIT_USAGE, RigError

    for backend, channel in [("virtual", "can0"), ("frobcan", "x"), ("socketcan", None)]:
        with pytest.raises(BackendError) as e:
            check_backend(backend, channel)
        assert isinstance(e.value, RigError) and e.value.exit_status == EXIT_USAGE, e.value
    with pytest.raises(BackendError) as e:
        open_bus("slcan", "/dev/no-such-adapter", 1_000_000)
    assert e.value.exit_status == EXIT_FAILURE


def test_the_silence_rule_is_the_designs_except_behind_a_pseudo_terminal() -> None:
    from rig.backends import SILENCE_S, SIMULATED_SILENCE_S, default_silence_s

    assert SILENCE_S == 0.050
    for backend, channel in [("socketcan", "can0"), ("slcan", "/dev/ttyACM0"), ("pcan", None)]:
        assert default_silence_s(backend, channel) == SILENCE_S
    assert default_silence_s("slcan", "/dev/pts/7") == SIMULATED_SILENCE_S > SILENCE_S


@pytest.fixture
def slcan_pty():
    """An slcan bus on a pseudo-terminal (``open_bus``, as ``rig run`` opens it) and the
    pty's other end, the adapter's."""
    import os

    master, slave = os.openpty()
    bus = open_bus("slcan", os.ttyname(slave), 1_000_000)
    os.set_blocking(master, False)
    try:
        yield bus, master
    finally:
        with contextlib.suppress(can.CanError):  # a full pty takes no "C" either
            bus.shutdown()
        os.close(master)
        os.close(slave)


def _read_all(fd: int) -> bytes:
    import os
    import select

    out = b""
    while select.select([fd], [], [], 0.2)[0]:
        try:
            out += os.read(fd, 65536)
        except BlockingIOError:
            break
    return out


def test_a_frame_the_adapter_takes_at_once_is_sent_however_short_the_timeout(slcan_pty):
    """pyserial raises a write timeout once the time has passed, even when the write
    succeeded (a thread that waited for the GIL): a sent frame is not a bus_error."""
    bus, master = slcan_pty
    _read_all(master)  # the setup commands
    bus.send(can.Message(arbitration_id=0x140, data=b"\x01\x02", is_extended_id=False),
             timeout=1e-9)  # fmt: skip
    assert _read_all(master) == b"t14020102\r"


def test_an_adapter_that_takes_no_byte_times_the_send_out(slcan_pty):
    bus, _ = slcan_pty
    msg = can.Message(arbitration_id=0x140, data=bytes(8), is_extended_id=False)
    with pytest.raises(can.CanOperationError, match="Could not write"):
        for _ in range(100_000):  # the pty's buffer fills up: nobody reads it
            bus.send(msg, timeout=0.01)


def test_a_byte_that_is_not_ascii_fails_one_read_not_every_read_after(slcan_pty):
    import os

    bus, master = slcan_pty
    os.write(master, b"\xff\xfe\r")
    with pytest.raises(can.CanOperationError):
        bus.recv(1.0)
    os.write(master, b"t1231AA\r")
    msg = bus.recv(1.0)
    assert msg is not None and (msg.arbitration_id, bytes(msg.data)) == (0x123, b"\xaa")


def test_what_the_port_holds_is_read_at_once_not_a_byte_per_system_call(slcan_pty):
    import os

    bus, master = slcan_pty
    port = bus.serialPortOrig
    reads = []
    read = port.read
    port.read = lambda n=1: reads.append(n) or read(n)
    os.write(master, b"t1602AABB\r" * 200)
    got = [bus.recv(1.0) for _ in range(200)]
    assert all(m is not None and bytes(m.data) == b"\xaa\xbb" for m in got)
    assert len(reads) < 20, len(reads)  # python-can's own: 2000
