"""The walker board's CAN codec: DBC, CRC, encode/decode and receive-side checks."""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import codec as cc
from drivers.crc import CHECK, crc8_sae_j1850

CODEC = cc.default_codec()
DRIVERS_DIR = Path(cc.__file__).parent

SAMPLES: list[cc.Frame] = [
    cc.HostEstop(cc.EstopReason.OPERATOR),
    cc.HostCmd(cc.Mode.TRACK, l1_d_m=0.3, l2_d_m=0.2512, swing_vel_ff_m_s=-1.2345, stance_leg=1),
    cc.HostCmd(cc.Mode.IDLE, l1_d_m=0.0, l2_d_m=0.5, swing_vel_ff_m_s=3.0, stance_leg=0),
    cc.HostCtrl(cc.Command.RESET_FAULTS, session_id=0xDEADBEEF),
    cc.BoardState(l1_m=0.4213, l2_m=0.3001, hip_rad=-0.4567, u1_n=306.3, u2_n=-149.1),
    cc.BoardState(l1_m=0.5, l2_m=0.0, hip_rad=2.0, u1_n=-500.0, u2_n=500.0),
    cc.LegAngles(
        theta1_rad=0.2345, theta2_rad=-1.999, theta1_dot_rad_s=1.234, theta2_dot_rad_s=-20.0
    ),
    cc.HeelStrike(foot_id=1, timestamp_us=2**32 - 1, event_count=255),
    cc.Heartbeat(cc.BoardStateCode.TRACKING, cc.FaultBits.IMU | cc.FaultBits.OVERTEMP, 7, 123456),
]
PROTECTED = [m for m in SAMPLES if not isinstance(m, cc.HostEstop)]


def sample(cls: type) -> cc.Frame:
    return next(m for m in SAMPLES if type(m) is cls)


def assert_close(frame: cc.Frame, got: cc.Frame, codec: cc.WalkerCodec = CODEC) -> None:
    assert type(got) is type(frame)
    for f in dataclasses.fields(frame):
        want, have = getattr(frame, f.name), getattr(got, f.name)
        if isinstance(want, float):
            step = codec.signal_for(frame, f.name).scale
            assert abs(have - want) <= step, (f.name, want, have, step)
        else:
            assert have == want and type(have) is type(want), (f.name, want, have)


# --- DBC -----------------------------------------------------------------------------


def test_dbc_frames_are_standard_at_most_8_bytes_estop_first() -> None:
    msgs = CODEC.database.messages
    assert {m.name for m in msgs} == {cls.FRAME for cls in cc.FRAME_TYPES}
    assert all(not m.is_extended_frame and m.frame_id <= 0x7FF and m.length <= 8 for m in msgs)
    by_id = sorted(msgs, key=lambda m: m.frame_id)
    assert [m.name for m in by_id[:2]] == ["HOST_ESTOP", "HOST_CTRL"]
    assert len({m.frame_id & 0xFF for m in msgs}) == len(msgs)  # CRC also binds the id
    for m in msgs:
        if m.name != "HOST_ESTOP":
            assert m.get_signal_by_name("CRC").length == 8
            assert m.get_signal_by_name("COUNTER").length == 4
    for name in ("HOST_CMD", "BOARD_STATE", "LEG_ANGLES"):
        assert CODEC.database.get_message_by_name(name).cycle_time == 1
    assert CODEC.database.get_message_by_name("HEARTBEAT").cycle_time == 50


def test_drivers_does_not_import_rig() -> None:
    for path in DRIVERS_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            else:
                continue
            assert not any(m == "rig" or m.startswith("rig.") for m in mods), path


# --- CRC -----------------------------------------------------------------------------


def _crc_bitwise(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def test_crc_check_value() -> None:
    assert crc8_sae_j1850(b"123456789") == 0x4B == CHECK
    assert crc8_sae_j1850(b"") == 0x00


@given(st.binary(max_size=16))
def test_crc_table_matches_bitwise(data: bytes) -> None:
    assert crc8_sae_j1850(data) == _crc_bitwise(data)


def test_crc_covers_id_low_byte_and_payload() -> None:
    frame_id, data = CODEC.encode(sample(cc.BoardState), 5)
    assert data[0] == crc8_sae_j1850(bytes([frame_id & 0xFF]) + data[1:])


# --- round trip ----------------------------------------------------------------------


@pytest.mark.parametrize("frame", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(frame: cc.Frame) -> None:
    frame_id, data = cc.encode(frame, 9)
    msg = CODEC.message_for(frame)
    assert frame_id == msg.frame_id and len(data) == msg.length
    got = cc.FrameDecoder().decode(frame_id, data)
    assert isinstance(got, cc.Decoded), got
    assert got.name == msg.name
    assert got.counter == (None if isinstance(frame, cc.HostEstop) else 9)
    assert_close(frame, got.value)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0, 0.5),
    st.floats(0, 0.5),
    st.floats(-2, 2),
    st.floats(-500, 500),
    st.floats(-500, 500),
    st.integers(0, 15),
)
def test_board_state_round_trip_property(l1, l2, hip, u1, u2, counter) -> None:
    frame = cc.BoardState(l1, l2, hip, u1, u2)
    got = cc.FrameDecoder().decode(*CODEC.encode(frame, counter))
    assert isinstance(got, cc.Decoded)
    assert_close(frame, got.value)


# --- encode policy -------------------------------------------------------------------


def test_host_frame_out_of_range_raises_clear_value_error() -> None:
    with pytest.raises(ValueError, match=r"HOST_CMD\.L1_D.*0\.6 m outside DBC range"):
        cc.encode(cc.HostCmd(cc.Mode.TRACK, 0.6, 0.2, 0.0, 0), 0)
    with pytest.raises(ValueError, match="SWING_VEL_FF"):
        cc.encode(cc.HostCmd(cc.Mode.TRACK, 0.3, 0.2, -3.5, 0), 0)
    with pytest.raises(ValueError, match="not finite"):
        cc.encode(cc.HostCmd(cc.Mode.TRACK, float("nan"), 0.2, 0.0, 0), 0)
    with pytest.raises(ValueError, match="not a Mode"):
        cc.encode(cc.HostCmd(3, 0.3, 0.2, 0.0, 0), 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="STANCE_LEG"):
        cc.encode(cc.HostCmd(cc.Mode.TRACK, 0.3, 0.2, 0.0, 2), 0)
    with pytest.raises(ValueError, match="counter"):
        cc.encode(sample(cc.HostCmd), 16)
    with pytest.raises(TypeError):
        cc.encode("HOST_CMD", 0)  # type: ignore[arg-type]


def test_board_frame_saturates_physical_values_but_not_integers() -> None:
    frame = cc.BoardState(l1_m=0.7, l2_m=-0.1, hip_rad=-3.0, u1_n=900.0, u2_n=-900.0)
    got = cc.FrameDecoder().decode(*cc.encode(frame, 0))
    assert isinstance(got, cc.Decoded)
    assert_close(cc.BoardState(0.5, 0.0, -2.0, 500.0, -500.0), got.value)
    with pytest.raises(ValueError, match="TIMESTAMP"):
        cc.encode(cc.HeelStrike(foot_id=0, timestamp_us=2**32, event_count=0), 0)
    with pytest.raises(ValueError, match="not finite"):
        cc.encode(cc.LegAngles(float("inf"), 0.0, 0.0, 0.0), 0)


# --- receive-side checks -------------------------------------------------------------


@pytest.mark.parametrize("frame", PROTECTED, ids=lambda m: type(m).__name__)
def test_any_single_flipped_bit_is_bad_crc(frame: cc.Frame) -> None:
    frame_id, data = cc.encode(frame, 4)
    dec = cc.FrameDecoder()
    for bit in range(8 * len(data)):
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        got = dec.decode(frame_id, bytes(bad))
        assert isinstance(got, cc.Rejected) and got.reason is cc.RejectReason.BAD_CRC, bit
    assert dec.stats == {cc.RejectReason.BAD_CRC: 8 * len(data)}
    assert isinstance(dec.decode(frame_id, data), cc.Decoded)


def test_frame_under_another_id_is_bad_crc() -> None:
    _, data = cc.encode(sample(cc.LegAngles), 0)
    got = cc.FrameDecoder().decode(CODEC.frame_id(cc.BoardState), data)
    assert isinstance(got, cc.Rejected) and got.reason == "bad_crc"


def test_wrong_length_is_bad_length() -> None:
    frame_id, data = cc.encode(sample(cc.HeelStrike), 0)
    dec = cc.FrameDecoder()
    for bad in (data[:-1], data + b"\x00", b""):
        got = dec.decode(frame_id, bad)
        assert isinstance(got, cc.Rejected) and got.reason is cc.RejectReason.BAD_LENGTH
    assert dec.stats["bad_length"] == 3


def test_unknown_and_extended_ids() -> None:
    _, data = cc.encode(sample(cc.BoardState), 0)
    dec = cc.FrameDecoder()
    for frame_id in (0x7FF, 0x000, 0x161, 0x800, -1):
        got = dec.decode(frame_id, data)
        assert isinstance(got, cc.Rejected) and got.reason is cc.RejectReason.UNKNOWN_ID
    got = dec.decode(CODEC.frame_id(cc.BoardState), data, is_extended=True)
    assert isinstance(got, cc.Rejected) and got.reason is cc.RejectReason.EXTENDED_ID
    assert dec.stats == {cc.RejectReason.UNKNOWN_ID: 5, cc.RejectReason.EXTENDED_ID: 1}


def _feed(dec: cc.FrameDecoder, frame: cc.Frame, counters: list[int]) -> list[str]:
    out = []
    for c in counters:
        got = dec.decode(*cc.encode(frame, c))
        out.append("ok" if isinstance(got, cc.Decoded) else got.reason.value)
    return out


def test_repeated_counter_rejected_and_counted() -> None:
    dec = cc.FrameDecoder()
    assert _feed(dec, sample(cc.HostCmd), [7, 8, 8, 8, 9]) == [
        "ok",
        "ok",
        "counter_repeat",
        "counter_repeat",
        "ok",
    ]
    assert dec.stats == {cc.RejectReason.COUNTER_REPEAT: 2}
    assert dec.accepted["HOST_CMD"] == 3


def test_skipped_counter_rejected_counted_and_resynced() -> None:
    dec = cc.FrameDecoder()
    assert _feed(dec, sample(cc.BoardState), [0, 1, 3, 4, 5, 12, 13]) == [
        "ok",
        "ok",
        "counter_skip",
        "ok",
        "ok",
        "counter_skip",
        "ok",
    ]
    assert dec.stats == {cc.RejectReason.COUNTER_SKIP: 2}


def test_counter_wraps_15_to_0() -> None:
    dec = cc.FrameDecoder()
    assert _feed(dec, sample(cc.LegAngles), [13, 14, 15, 0, 1]) == ["ok"] * 5
    assert not dec.stats


def test_counter_is_tracked_per_id_and_reset() -> None:
    dec = cc.FrameDecoder()
    assert _feed(dec, sample(cc.BoardState), [5, 6]) == ["ok", "ok"]
    assert _feed(dec, sample(cc.LegAngles), [0]) == ["ok"]  # first frame of its own id
    assert _feed(dec, sample(cc.BoardState), [7]) == ["ok"]
    dec.reset(CODEC.frame_id(cc.BoardState))
    assert _feed(dec, sample(cc.BoardState), [7]) == ["ok"]  # repeat forgotten after reset


def test_decode_error_for_enum_outside_val_table() -> None:
    msg = CODEC.message_for(cc.HostCmd)
    raw = msg.encode(
        {"CRC": 0, "COUNTER": 0, "MODE": 3, "STANCE_LEG": 0, "L1_D": 0, "L2_D": 0,
         "SWING_VEL_FF": 0},
        scaling=False,
        strict=False,
    )  # fmt: skip
    data = bytes([crc8_sae_j1850(bytes([msg.frame_id & 0xFF]) + raw[1:])]) + raw[1:]
    dec = cc.FrameDecoder()
    got = dec.decode(msg.frame_id, data)
    assert isinstance(got, cc.Rejected) and got.reason is cc.RejectReason.DECODE_ERROR
    assert "MODE" in got.detail or "Mode" in got.detail


def test_estop_accepted_at_any_length() -> None:
    estop_id = CODEC.frame_id(cc.HostEstop)
    dec = cc.FrameDecoder()
    for data in (b"", b"\x01", b"\x02\xff\xff", b"\xee" * 8):
        got = dec.decode(estop_id, data)
        assert isinstance(got, cc.Decoded) and isinstance(got.value, cc.HostEstop)
    assert not dec.stats


KNOWN_IDS = [m.frame_id for m in CODEC.database.messages]


@st.composite
def valid_crc_frames(draw: st.DrawFn) -> tuple[int, bytes, bool]:
    """A known id with random payload of the right length and a correct CRC."""
    msg = CODEC.database.get_message_by_frame_id(draw(st.sampled_from(KNOWN_IDS)))
    body = draw(st.binary(min_size=msg.length - 1, max_size=msg.length - 1))
    crc = crc8_sae_j1850(bytes([msg.frame_id & 0xFF]) + body)
    return msg.frame_id, bytes([crc]) + body, False


bus_input = st.one_of(
    st.tuples(
        st.one_of(st.sampled_from(KNOWN_IDS), st.integers(-10, 0x1FFFFFFF)),
        st.binary(min_size=0, max_size=8),
        st.booleans(),
    ),
    valid_crc_frames(),
)


@settings(max_examples=1000, deadline=None)
@given(st.lists(bus_input, min_size=1, max_size=20))
def test_decode_never_raises(frames: list[tuple[int, bytes, bool]]) -> None:
    dec = cc.FrameDecoder()
    for frame_id, data, is_extended in frames:
        got = dec.decode(frame_id, data, is_extended=is_extended)
        assert isinstance(got, cc.Decoded | cc.Rejected)
        if isinstance(got, cc.Rejected):
            assert isinstance(got.reason, cc.RejectReason)
    assert sum(dec.stats.values()) + sum(dec.accepted.values()) == len(frames)


def test_decode_never_raises_on_garbage_types() -> None:
    dec = cc.FrameDecoder()
    for frame_id, data in ((None, b""), ("0x160", b""), (0x160, None), (0x160, 12345678)):
        got = dec.decode(frame_id, data)  # type: ignore[arg-type]
        assert isinstance(got, cc.Rejected)


# --- the codec follows the DBC -------------------------------------------------------


def test_codec_follows_the_dbc_scale(tmp_path: Path) -> None:
    text = cc.DEFAULT_DBC_PATH.read_text()
    pattern = r"(SG_ U1 : 46\|9@1- )\(2,0\)"
    assert re.search(pattern, text)
    copy = tmp_path / "walker_board_u1_scale1.dbc"
    copy.write_text(re.sub(pattern, r"\g<1>(1,0)", text))
    halved = cc.WalkerCodec(copy)
    assert halved.signal_for(cc.BoardState, "u1_n").scale == 1

    frame_id, data = cc.encode(cc.BoardState(0.3, 0.3, 0.1, u1_n=300.0, u2_n=-100.0), 0)
    shipped = cc.FrameDecoder().decode(frame_id, data)
    modified = cc.FrameDecoder(halved).decode(frame_id, data)
    assert isinstance(shipped, cc.Decoded) and isinstance(modified, cc.Decoded)
    assert shipped.value.u1_n == pytest.approx(300.0)
    assert modified.value.u1_n == pytest.approx(150.0)  # same raw bits, DBC scale 1 N/bit
    assert modified.value.u2_n == pytest.approx(-100.0)  # untouched signal unchanged


def test_codec_refuses_a_dbc_whose_enum_table_drifted(tmp_path: Path) -> None:
    text = cc.DEFAULT_DBC_PATH.read_text().replace('2 "TRACK"', '2 "FOLLOW"')
    copy = tmp_path / "drifted.dbc"
    copy.write_text(text)
    with pytest.raises(ValueError, match="MODE"):
        cc.WalkerCodec(copy)


# --- the compiled bit layout agrees with cantools' own encoder and decoder -----------


@pytest.mark.parametrize("frame", PROTECTED, ids=lambda m: type(m).__name__)
def test_fast_layout_matches_cantools(frame: cc.Frame) -> None:
    """The codec packs bits itself (for speed); cantools, reading the same DBC, must agree."""
    frame_id, data = CODEC.encode(frame, 11)
    msg = CODEC.message_for(frame)
    decoded = msg.decode(data, decode_choices=False, scaling=True)
    assert decoded["COUNTER"] == 11
    for f in dataclasses.fields(frame):
        sig = CODEC.signal_for(frame, f.name)
        assert abs(decoded[sig.name] - float(getattr(frame, f.name))) <= sig.scale
    values = dict(decoded, CRC=data[0])
    assert msg.encode(values, scaling=True, strict=True) == data


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(PROTECTED), st.binary(min_size=8, max_size=8))
def test_fast_decode_matches_cantools_on_random_payloads(frame: cc.Frame, raw: bytes) -> None:
    msg = CODEC.message_for(frame)
    data = bytearray(raw[: msg.length])
    data[0] = CODEC._crc(CODEC._by_class[type(frame)], bytes(data))
    got = cc.FrameDecoder().decode(msg.frame_id, bytes(data))
    ref = msg.decode(bytes(data), decode_choices=False, scaling=True)
    if isinstance(got, cc.Decoded):
        for f in dataclasses.fields(got.value):
            sig = CODEC.signal_for(frame, f.name)
            assert abs(float(getattr(got.value, f.name)) - ref[sig.name]) < 1e-9
    else:
        assert got.reason == cc.RejectReason.DECODE_ERROR


@pytest.mark.parametrize("frame", PROTECTED, ids=lambda m: type(m).__name__)
def test_encode_values_is_encode_of_the_frame(frame: cc.Frame) -> None:
    values = tuple(getattr(frame, f.name) for f in dataclasses.fields(frame))
    assert CODEC.encode_values(type(frame), values, 7) == CODEC.encode(frame, 7)


def test_encode_values_saturates_board_frames_like_encode() -> None:
    values = (0.9, -0.1, 3.0, 900.0, -900.0)  # outside the DBC ranges: the board saturates
    assert CODEC.encode_values(cc.BoardState, values, 2) == CODEC.encode(cc.BoardState(*values), 2)
