"""CAN bus load at the nominal frame rates, computed from the DBC (sizes and cycle times).

A classical CAN 2.0A data frame with n data bytes has 47 + 8n bits, of which the 34 + 8n
between start-of-frame and the CRC are bit-stuffed: at worst one stuff bit per 4 bits
after the first, floor((34 + 8n - 1) / 4). Event frames get an assumed worst-case rate.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.codec import WalkerCodec, default_codec

#: Assumed worst-case rates of event frames (Hz): a heel strike per foot every 0.25 s,
#: a control command or an E-STOP at most once a second.
EVENT_RATES_HZ = {"HEEL_STRIKE": 8.0, "HOST_CTRL": 1.0, "HOST_ESTOP": 1.0}


def frame_bits_worst_case(n_bytes: int) -> int:
    """Bits on the wire for a standard-id data frame, worst-case stuffing, with IFS."""
    return 47 + 8 * n_bytes + (34 + 8 * n_bytes - 1) // 4


@dataclass(frozen=True)
class FrameLoad:
    name: str
    n_bytes: int
    rate_hz: float
    bits: int
    kbit_s: float


def bus_load(
    bitrate_bit_s: float = 1_000_000, codec: WalkerCodec | None = None
) -> tuple[float, list[FrameLoad]]:
    """(fraction of the bitrate used, per-frame loads) at the DBC's nominal rates."""
    codec = codec or default_codec()
    rows = []
    for msg in codec.database.messages:
        cycle_ms = msg.cycle_time
        rate = 1000.0 / cycle_ms if cycle_ms else EVENT_RATES_HZ.get(msg.name, 1.0)
        bits = frame_bits_worst_case(msg.length)
        rows.append(FrameLoad(msg.name, msg.length, rate, bits, bits * rate / 1e3))
    total = sum(r.kbit_s for r in rows) * 1e3
    return total / bitrate_bit_s, rows
