"""CRC-8/SAE-J1850, the end-to-end checksum of the walker board's CAN frames.

Parameters (Rocksoft model, as catalogued by Greg Cook's CRC catalogue):

- width 8, polynomial ``0x1D`` (x^8 + x^4 + x^3 + x^2 + 1), MSB first (not reflected)
- init ``0xFF``, xorout ``0xFF``, refin = refout = false
- check value: ``crc8_sae_j1850(b"123456789") == 0x4B``

What a frame's CRC covers (the frame id's low byte, then every payload byte except
the CRC byte) is defined in ``walker_board.dbc`` and applied by :mod:`drivers.codec`.
"""

from __future__ import annotations

POLY = 0x1D
INIT = 0xFF
XOROUT = 0xFF
CHECK = 0x4B
"""CRC of the ASCII bytes ``123456789``."""


def _make_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _make_table(POLY)


def crc8_sae_j1850(data: bytes | bytearray | memoryview) -> int:
    """CRC-8/SAE-J1850 of ``data`` (table-driven, one lookup per byte)."""
    crc = INIT
    for byte in bytes(data):
        crc = _TABLE[crc ^ byte]
    return crc ^ XOROUT


def crc8_after(prefix: bytes) -> int:
    """The CRC register after ``prefix``: start ``crc8_continue`` from it."""
    crc = INIT
    for byte in prefix:
        crc = _TABLE[crc ^ byte]
    return crc


def crc8_continue(state: int, data: bytes | bytearray | memoryview) -> int:
    """``crc8_sae_j1850(prefix + data)`` given ``state = crc8_after(prefix)``: the frame id
    byte is the same for every frame of an id, so its step is done once."""
    crc = state
    for byte in data:
        crc = _TABLE[crc ^ byte]
    return crc ^ XOROUT
