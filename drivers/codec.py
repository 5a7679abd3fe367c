"""Encode and decode the walker board's CAN frames, as described by ``walker_board.dbc``.

The DBC is the single source of truth: frame ids, lengths, bit layout, scaling, ranges
and enum tables all come from it (loaded once with cantools). This module only adds the
typed dataclasses (one per frame, units in the field names), the end-to-end protection
(CRC-8/SAE-J1850 in byte 0, 4-bit rolling COUNTER in the low nibble of byte 1, see the
DBC's comments) and the receive-side checks. At construction the codec checks that
every dataclass field names a DBC signal, that every DBC signal is mapped and that the
Python enums equal the DBC's ``VAL_`` tables, so code and DBC cannot drift apart.

Encoding (``encode``):

- Host->board frames (sender ``HOST`` in the DBC) are host-controlled: a value outside
  the DBC's ``[min|max]`` raises ``ValueError`` naming the frame, signal and range.
  Clamping setpoints to the leg's stroke is the caller's job, done deliberately.
- Board->host frames (sender ``BOARD``, encoded by the simulated board) saturate
  physical (float) values at the DBC range, as a real board's sensor encoding does.
- Integers (enums, ids, counters, timestamps) are never clamped: out of range, or not
  an enum member, is a ``ValueError`` on both sides. The board wraps its own counters.
- NaN/inf is always a ``ValueError``.

Decoding (``FrameDecoder.decode``) never raises on bus input. Checks, in order:
extended id, unknown id, length (exactly the DBC length), CRC, counter, decode (enum
value in its ``VAL_`` table, physical value inside the DBC range). The counter is
tracked per frame id: the first frame of an id is accepted whatever its counter; then
+1 (mod 16, so 15 -> 0) is accepted, an equal counter is ``counter_repeat`` and any
other jump is ``counter_skip``. A skipped-counter frame is *rejected* (its payload is
not delivered, since frames were lost in between) but the counter resyncs to it, so the
next in-sequence frame is accepted again. A repeat does not move the counter. A frame
with a good CRC and counter that fails to decode still advances the counter. A 4-bit
counter cannot see a loss of exactly 16k frames; the 20 ms / 50 ms timeouts cover that.

HOST_ESTOP has no CRC or counter and is accepted at any length 0..8 (its reason byte is
read if present; missing or unknown reads as UNSPECIFIED): any reception is an E-STOP.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import typing
from collections import Counter
from pathlib import Path
from typing import Any, ClassVar

import cantools
from cantools.database.can import Database, Message, Signal

from .crc import crc8_after, crc8_continue

DEFAULT_DBC_PATH = Path(__file__).with_name("walker_board.dbc")

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "COUNTER"
COUNTER_MODULO = 16
MAX_STANDARD_ID = 0x7FF


# --- enums (checked against the DBC VAL_ tables at codec construction) ---------------


class EstopReason(enum.IntEnum):
    UNSPECIFIED = 0
    OPERATOR = 1
    HOST_WATCHDOG = 2
    HOST_FAULT = 3


class Mode(enum.IntEnum):
    IDLE = 0
    HOLD = 1
    TRACK = 2


class Command(enum.IntEnum):
    ARM = 1
    DISARM = 2
    RESET_FAULTS = 3


class BoardStateCode(enum.IntEnum):
    BOOT = 0
    IDLE = 1
    ARMED = 2
    TRACKING = 3
    FAULT = 4
    ESTOP = 5


class FaultBits(enum.IntFlag):
    """HEARTBEAT.FAULT_BITS, as documented in the DBC comment of that signal."""

    NONE = 0
    CMD_TIMEOUT = 1 << 0
    OVERCURRENT = 1 << 1
    STROKE_LIMIT = 1 << 2
    IMU = 1 << 3
    ENCODER = 1 << 4
    BUS_ERROR = 1 << 5
    OVERTEMP = 1 << 6
    UNDERVOLTAGE = 1 << 7


# --- frame dataclasses -------------------------------------------------------------


def _sig(name: str) -> Any:
    """A dataclass field carried by DBC signal ``name``."""
    return dataclasses.field(metadata={"signal": name})


@dataclasses.dataclass(frozen=True)
class HostEstop:
    FRAME: ClassVar[str] = "HOST_ESTOP"
    reason: EstopReason = dataclasses.field(
        default=EstopReason.UNSPECIFIED, metadata={"signal": "REASON"}
    )


@dataclasses.dataclass(frozen=True)
class HostCmd:
    FRAME: ClassVar[str] = "HOST_CMD"
    mode: Mode = _sig("MODE")
    l1_d_m: float = _sig("L1_D")
    l2_d_m: float = _sig("L2_D")
    swing_vel_ff_m_s: float = _sig("SWING_VEL_FF")
    stance_leg: int = _sig("STANCE_LEG")


@dataclasses.dataclass(frozen=True)
class HostCtrl:
    FRAME: ClassVar[str] = "HOST_CTRL"
    command: Command = _sig("COMMAND")
    session_id: int = _sig("SESSION_ID")


@dataclasses.dataclass(frozen=True)
class BoardState:
    FRAME: ClassVar[str] = "BOARD_STATE"
    l1_m: float = _sig("L1")
    l2_m: float = _sig("L2")
    hip_rad: float = _sig("HIP_ANGLE")
    u1_n: float = _sig("U1")
    u2_n: float = _sig("U2")


@dataclasses.dataclass(frozen=True)
class LegAngles:
    FRAME: ClassVar[str] = "LEG_ANGLES"
    theta1_rad: float = _sig("THETA1")
    theta2_rad: float = _sig("THETA2")
    theta1_dot_rad_s: float = _sig("THETA1_DOT")
    theta2_dot_rad_s: float = _sig("THETA2_DOT")


@dataclasses.dataclass(frozen=True)
class HeelStrike:
    FRAME: ClassVar[str] = "HEEL_STRIKE"
    foot_id: int = _sig("FOOT_ID")
    timestamp_us: int = _sig("TIMESTAMP")
    event_count: int = _sig("EVENT_COUNT")


@dataclasses.dataclass(frozen=True)
class Heartbeat:
    FRAME: ClassVar[str] = "HEARTBEAT"
    state: BoardStateCode = _sig("STATE")
    fault_bits: FaultBits = _sig("FAULT_BITS")
    boot_id: int = _sig("BOOT_ID")
    uptime_ms: int = _sig("UPTIME")


Frame = HostEstop | HostCmd | HostCtrl | BoardState | LegAngles | HeelStrike | Heartbeat
FRAME_TYPES: tuple[type, ...] = typing.get_args(Frame)


# --- decode results ------------------------------------------------------------------


class RejectReason(enum.StrEnum):
    UNKNOWN_ID = "unknown_id"
    BAD_LENGTH = "bad_length"
    BAD_CRC = "bad_crc"
    COUNTER_REPEAT = "counter_repeat"
    COUNTER_SKIP = "counter_skip"
    EXTENDED_ID = "extended_id"
    DECODE_ERROR = "decode_error"


class Decoded(typing.NamedTuple):
    """An accepted frame (a named tuple: built for every frame at 3 kHz, so kept cheap)."""

    arbitration_id: int
    name: str
    counter: int | None
    """The frame's rolling counter; None for HOST_ESTOP."""
    value: Frame


@dataclasses.dataclass(frozen=True)
class Rejected:
    arbitration_id: Any
    reason: RejectReason
    detail: str = ""


# --- codec ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Bits:
    """One signal's place in the frame, read from the DBC: little-endian bit ``start``."""

    start: int
    length: int
    signed: bool
    scale: float
    offset: float

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    @staticmethod
    def of(sig: Signal) -> _Bits:
        return _Bits(sig.start, sig.length, sig.is_signed, float(sig.scale), float(sig.offset))

    def insert(self, raw: int) -> int:
        lo, hi = (
            (-(1 << (self.length - 1)), (1 << (self.length - 1)) - 1)
            if self.signed
            else (
                0,
                self.mask,
            )
        )
        if not lo <= raw <= hi:
            raise ValueError(f"raw value {raw} does not fit {self.length} bits")
        return (raw & self.mask) << self.start


@dataclasses.dataclass(frozen=True)
class _Field:
    name: str
    signal: Signal
    kind: type  # float, int, or an IntEnum/IntFlag subclass
    bits: _Bits
    scaled: bool
    """True when the DBC gives the signal a scale or offset (physical value is a float)."""


@dataclasses.dataclass(frozen=True)
class _Spec:
    cls: type
    message: Message
    fields: tuple[_Field, ...]
    crc_byte: int | None
    clamp: bool
    any_length: bool
    counter_bits: _Bits | None
    id_byte: bytes
    """The frame id's low byte, the first byte the CRC covers."""
    crc_state: int = 0
    """The CRC register after the id byte."""
    fast_encode: Any = None
    fast_encode_tuple: Any = None
    fast_decode: Any = None


class WalkerCodec:
    """The DBC, loaded once, plus the frame dataclasses bound to its messages."""

    def __init__(self, dbc_path: str | Path = DEFAULT_DBC_PATH) -> None:
        self.dbc_path = Path(dbc_path)
        db = cantools.database.load_file(str(self.dbc_path))
        if not isinstance(db, Database):
            raise ValueError(f"{self.dbc_path} is not a CAN database")
        self.database: Database = db
        self._by_class: dict[type, _Spec] = {}
        self._by_name: dict[str, _Spec] = {}
        for cls in FRAME_TYPES:
            spec = self._bind(cls)
            if spec.crc_byte is not None:
                spec = dataclasses.replace(spec, **_compile(spec))
            self._by_class[cls] = spec
            self._by_name[spec.message.name] = spec
        self._by_id = {s.message.frame_id: s for s in self._by_name.values()}

    def _bind(self, cls: type) -> _Spec:
        name = cls.FRAME  # type: ignore[attr-defined]
        try:
            msg = self.database.get_message_by_name(name)
        except KeyError:
            raise ValueError(f"{self.dbc_path}: no message {name}") from None
        if msg.is_extended_frame or msg.frame_id > MAX_STANDARD_ID or msg.length > 8:
            raise ValueError(f"{name}: must be an 11-bit id and at most 8 bytes")
        hints = typing.get_type_hints(cls)
        fields = []
        for f in dataclasses.fields(cls):
            sig_name = f.metadata["signal"]
            try:
                sig = msg.get_signal_by_name(sig_name)
            except KeyError:
                raise ValueError(f"{name}: DBC has no signal {sig_name}") from None
            kind = hints[f.name]
            if isinstance(kind, type) and issubclass(kind, enum.IntEnum):
                dbc_table = {int(k): str(v) for k, v in (sig.choices or {}).items()}
                py_table = {m.value: m.name for m in kind}
                if dbc_table != py_table:
                    raise ValueError(f"{name}.{sig_name}: VAL_ {dbc_table} != {kind.__name__}")
            if sig.byte_order != "little_endian" or sig.is_float:
                raise ValueError(f"{name}.{sig_name}: only little-endian integer signals")
            scaled = not (sig.scale == 1 and sig.offset == 0)
            fields.append(_Field(f.name, sig, kind, _Bits.of(sig), scaled))
        mapped = {f.signal.name for f in fields}
        names = {s.name for s in msg.signals}
        protected = CRC_SIGNAL in names
        if protected != (COUNTER_SIGNAL in names):
            raise ValueError(f"{name}: CRC and COUNTER come together")
        extra = names - mapped - ({CRC_SIGNAL, COUNTER_SIGNAL} if protected else set())
        if extra:
            raise ValueError(f"{name}: DBC signals {sorted(extra)} are not mapped")
        crc_byte = None
        counter_bits = None
        if protected:
            crc = msg.get_signal_by_name(CRC_SIGNAL)
            ctr = msg.get_signal_by_name(COUNTER_SIGNAL)
            if crc.length != 8 or crc.start % 8 or crc.byte_order != "little_endian":
                raise ValueError(f"{name}: CRC must be one whole byte")
            if ctr.length != 4 or ctr.is_signed:
                raise ValueError(f"{name}: COUNTER must be 4-bit unsigned")
            crc_byte = crc.start // 8
            counter_bits = _Bits.of(ctr)
        return _Spec(
            cls=cls,
            message=msg,
            fields=tuple(fields),
            crc_byte=crc_byte,
            clamp="BOARD" in msg.senders,
            any_length=not protected and name == "HOST_ESTOP",
            counter_bits=counter_bits,
            id_byte=bytes([msg.frame_id & 0xFF]),
            crc_state=crc8_after(bytes([msg.frame_id & 0xFF])),
        )

    # --- lookup ---

    def message_for(self, frame: type | Frame) -> Message:
        cls = frame if isinstance(frame, type) else type(frame)
        return self._by_class[cls].message

    def frame_id(self, frame: type | Frame) -> int:
        return self.message_for(frame).frame_id

    def signal_for(self, frame: type | Frame, field_name: str) -> Signal:
        cls = frame if isinstance(frame, type) else type(frame)
        for f in self._by_class[cls].fields:
            if f.name == field_name:
                return f.signal
        raise KeyError(f"{cls.__name__} has no field {field_name}")

    # --- CRC ---

    def _crc(self, spec: _Spec, data: bytes) -> int:
        """The frame's CRC: over the id's low byte (``crc_state``), then every payload
        byte but the CRC byte. The decoder and the compiled encoder compute the same."""
        c = spec.crc_byte
        assert c is not None
        return crc8_continue(spec.crc_state, data[1:] if c == 0 else data[:c] + data[c + 1 :])

    # --- encode ---

    def encode(self, msg: Frame, counter: int = 0) -> tuple[int, bytes]:
        """``(arbitration_id, payload)`` for ``msg``, with COUNTER = ``counter`` and the CRC.

        ``counter`` (0..15) is ignored for HOST_ESTOP, which has none. Raises
        ``TypeError`` for a non-frame and ``ValueError`` for a value the DBC cannot
        carry (see the module docstring for the clamping policy).
        """
        spec = self._by_class.get(type(msg))
        if spec is None:
            raise TypeError(f"not a walker frame: {msg!r}")
        if spec.fast_encode is not None:
            try:
                return spec.message.frame_id, spec.fast_encode(msg, counter)
            except _SlowPath:
                pass  # the general path below explains what is wrong, or clamps
        name = spec.message.name
        word = 0
        try:
            for f in spec.fields:
                value = self._encode_value(spec, f, getattr(msg, f.name))
                raw = round((value - f.bits.offset) / f.bits.scale) if f.scaled else int(value)
                word |= f.bits.insert(raw)
        except ValueError as exc:
            raise ValueError(f"{name}: cannot encode {msg}: {exc}") from None
        if spec.counter_bits is not None:
            if isinstance(counter, bool) or not isinstance(counter, int):
                raise ValueError(f"{name}: counter must be an int, got {counter!r}")
            if not 0 <= counter < COUNTER_MODULO:
                raise ValueError(f"{name}: counter {counter} outside 0..{COUNTER_MODULO - 1}")
            word |= spec.counter_bits.insert(counter)
        data = bytearray(word.to_bytes(spec.message.length, "little"))
        if spec.crc_byte is not None:
            data[spec.crc_byte] = self._crc(spec, bytes(data))
        return spec.message.frame_id, bytes(data)

    def encode_values(self, cls: type, values: tuple, counter: int = 0) -> tuple[int, bytes]:
        """``encode(cls(*values), counter)`` without building the frame object first: the
        virtual board sends two frames a millisecond. Same checks, same result."""
        spec = self._by_class[cls]
        if spec.fast_encode_tuple is not None:
            try:
                return spec.message.frame_id, spec.fast_encode_tuple(values, counter)
            except _SlowPath:
                pass
        return self.encode(cls(*values), counter)

    @staticmethod
    def _encode_value(spec: _Spec, f: _Field, value: Any) -> int | float:
        where = f"{spec.message.name}.{f.signal.name} ({f.name})"
        sig = f.signal
        lo, hi = sig.minimum, sig.maximum
        if issubclass(f.kind, enum.Enum):
            try:
                return int(f.kind(value))
            except (ValueError, TypeError):
                raise ValueError(f"{where}: {value!r} is not a {f.kind.__name__}") from None
        if f.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{where}: expected an int, got {value!r}")
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                raise ValueError(f"{where}: {value} outside DBC range [{lo}, {hi}]")
            return value
        try:
            x = float(value)
        except (ValueError, TypeError):
            raise ValueError(f"{where}: expected a number, got {value!r}") from None
        if not math.isfinite(x):
            raise ValueError(f"{where}: {x} is not finite")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            if not spec.clamp:
                unit = f" {sig.unit}" if sig.unit else ""
                raise ValueError(f"{where}: {x}{unit} outside DBC range [{lo}, {hi}]")
            x = min(max(x, lo if lo is not None else x), hi if hi is not None else x)
        return x


class _SlowPath(Exception):  # noqa: N818 - a signal, not an error
    """The compiled encoder met a value it does not handle; the general path decides."""


def _compile(spec: _Spec) -> dict[str, Any]:
    """Python source for one message's encoder and decoder, generated from its DBC layout.

    Per-signal shifts, masks, scales and limits become constants, which makes a frame
    about five times cheaper than interpreting the layout (the 1 kHz loop runs several
    per period). The generated encoder takes only the plain path (values in range, of
    the right type) and otherwise raises ``_SlowPath``, so that the general encoder
    produces the error or the saturation; the decoder is complete.
    """
    msg = spec.message
    ns: dict[str, Any] = {"_SlowPath": _SlowPath, "_crc8": crc8_continue, "cls": spec.cls}
    ns["_crc0"] = crc8_after(spec.id_byte)
    enc = ["def encode(m, counter):", "    try:", "        w = 0"]
    tup = ["def encode_tuple(m, counter):", "    try:", "        w = 0"]
    dec = ["def decode(w):"]
    args = []
    for i, f in enumerate(spec.fields):
        b, sig = f.bits, f.signal
        lo, hi = sig.minimum, sig.maximum
        ns[f"K{i}"] = f.kind
        if issubclass(f.kind, enum.Enum):
            pack = [f"        if type(v) is not K{i}: raise _SlowPath", "        r = int(v)"]
        elif f.kind is int:
            pack = [f"        if type(v) is not int or not {lo!r} <= v <= {hi!r}:"]
            pack += ["            raise _SlowPath", "        r = v"]
        else:
            pack = [f"        if not {lo!r} <= v <= {hi!r}: raise _SlowPath"]
            pack += [f"        r = round((v - {b.offset!r}) / {b.scale!r})"]
        if b.signed:
            pack += [f"        r &= {b.mask}"]
        pack += [f"        w |= r << {b.start}"]
        enc += [f"        v = m.{f.name}", *pack]
        tup += [f"        v = m[{i}]", *pack]
        dec += [f"    r = (w >> {b.start}) & {b.mask}"]
        if b.signed:
            dec += [f"    if r >= {1 << (b.length - 1)}: r -= {1 << b.length}"]
        v = f"r * {b.scale!r} + {b.offset!r}" if f.scaled else "r"
        tol = abs(sig.scale) / 2
        dec += [f"    v{i} = {v}"]
        if lo is not None and hi is not None:
            dec += [f"    if v{i} < {lo - tol!r} or v{i} > {hi + tol!r}:"]
            dec += [f"        raise ValueError(f'{sig.name} = {{v{i}}} outside [{lo}, {hi}]')"]
        if issubclass(f.kind, enum.Enum):
            dec += [f"    v{i} = K{i}(int(v{i}))"]
        elif f.kind is int:
            dec += [f"    v{i} = int(v{i})"]
        else:
            dec += [f"    v{i} = float(v{i})"]
        args.append(f"v{i}")
    assert spec.counter_bits is not None and spec.crc_byte is not None
    c = spec.crc_byte
    tail = [
        "        if type(counter) is not int or not 0 <= counter < 16: raise _SlowPath",
        f"        w |= counter << {spec.counter_bits.start}",
        "    except TypeError:",
        "        raise _SlowPath from None",
        f"    d = bytearray(w.to_bytes({msg.length}, 'little'))",
        f"    d[{c}] = _crc8(_crc0, bytes(d[:{c}]) + bytes(d[{c + 1}:]))"
        if c
        else "    d[0] = _crc8(_crc0, memoryview(d)[1:])",
        "    return bytes(d)",
    ]
    enc += tail
    tup += tail
    dec += [f"    return cls({', '.join(args)})"]
    source = "\n\n".join("\n".join(x) for x in (enc, tup, dec))
    exec(source, ns)  # noqa: S102 - source built above
    return {
        "fast_encode": ns["encode"],
        "fast_encode_tuple": ns["encode_tuple"],
        "fast_decode": ns["decode"],
    }


@functools.cache
def default_codec() -> WalkerCodec:
    """The codec for the shipped ``walker_board.dbc``, loaded on first use, once."""
    return WalkerCodec()


def encode(msg: Frame, counter: int = 0) -> tuple[int, bytes]:
    """``default_codec().encode(msg, counter)``."""
    return default_codec().encode(msg, counter)


class FrameDecoder:
    """Checks and decodes received frames; one instance per receiving endpoint.

    ``decode`` never raises: it returns :class:`Decoded` or :class:`Rejected`. ``stats``
    counts rejections per :class:`RejectReason` (``stats["bad_crc"]`` works too);
    ``accepted`` counts delivered frames per frame name.
    """

    def __init__(self, codec: WalkerCodec | None = None) -> None:
        self.codec = codec if codec is not None else default_codec()
        self.stats: Counter[RejectReason] = Counter()
        self.accepted: Counter[str] = Counter()
        self._last_counter: dict[int, int] = {}

    def reset(self, arbitration_id: int | None = None) -> None:
        """Forget the counter state (of one id, or all): the next frame is a first frame."""
        if arbitration_id is None:
            self._last_counter.clear()
        else:
            self._last_counter.pop(arbitration_id, None)

    def _reject(self, arbitration_id: Any, reason: RejectReason, detail: str) -> Rejected:
        self.stats[reason] += 1
        return Rejected(arbitration_id, reason, detail)

    def decode(
        self, arbitration_id: int, data: bytes, is_extended: bool = False
    ) -> Decoded | Rejected:
        try:
            return self._decode(arbitration_id, data, is_extended)
        except Exception as exc:  # last line of defence: bus input never raises
            return self._reject(arbitration_id, RejectReason.DECODE_ERROR, repr(exc))

    def _decode(self, arbitration_id: Any, data: Any, is_extended: bool) -> Decoded | Rejected:
        R = RejectReason
        if is_extended:
            return self._reject(arbitration_id, R.EXTENDED_ID, "29-bit id")
        spec = self.codec._by_id.get(arbitration_id) if type(arbitration_id) is int else None
        if spec is None:
            if isinstance(arbitration_id, bool) or not isinstance(arbitration_id, int):
                return self._reject(arbitration_id, R.DECODE_ERROR, f"id {arbitration_id!r}")
            return self._reject(arbitration_id, R.UNKNOWN_ID, f"{arbitration_id:#05x}")
        msg = spec.message
        payload = bytes(data)
        if spec.any_length:
            return self._decode_estop(spec, payload)
        if len(payload) != msg.length:
            return self._reject(
                arbitration_id, R.BAD_LENGTH, f"{msg.name}: {len(payload)} != {msg.length}"
            )
        c = spec.crc_byte
        assert c is not None and spec.counter_bits is not None
        want = self.codec._crc(spec, payload)
        if payload[c] != want:
            return self._reject(
                arbitration_id, R.BAD_CRC, f"{msg.name}: {payload[c]:#04x} != {want:#04x}"
            )
        word = int.from_bytes(payload, "little")
        counter = (word >> spec.counter_bits.start) & 0xF
        last = self._last_counter.get(arbitration_id)
        self._last_counter[arbitration_id] = counter  # first frame, in sequence, or resync
        if last is not None and (counter - last) % COUNTER_MODULO != 1:
            if counter == last:
                return self._reject(arbitration_id, R.COUNTER_REPEAT, f"{msg.name}: {counter}")
            return self._reject(arbitration_id, R.COUNTER_SKIP, f"{msg.name}: {last} -> {counter}")
        try:
            value = spec.fast_decode(word)
        except ValueError as exc:
            return self._reject(arbitration_id, R.DECODE_ERROR, f"{msg.name}: {exc}")
        self.accepted[msg.name] += 1
        return Decoded(arbitration_id, msg.name, counter, value)

    def _decode_estop(self, spec: _Spec, payload: bytes) -> Decoded:
        reason = EstopReason.UNSPECIFIED
        if payload:
            code = payload[0]
            if code in EstopReason._value2member_map_:
                reason = EstopReason(code)
        self.accepted[spec.message.name] += 1
        return Decoded(spec.message.frame_id, spec.message.name, None, HostEstop(reason))
