"""Opening the CAN interface: python-can's configuration honoured, clear errors otherwise."""

from __future__ import annotations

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
