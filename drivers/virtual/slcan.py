"""The virtual board's end of an slcan (LAWICEL ASCII) serial link, on a pseudo-terminal.

The host opens the pty's slave side (``PtySlcanPort.path``, a ``/dev/pts/N``) with
python-can's real ``slcan`` interface, exactly as it would a USB-CAN adapter; the
board reads and writes the master side through ``SlcanBoardBus``, a python-can bus
with the surface ``VirtualBoard`` uses (``send(msg)``, ``recv(timeout)``).

The adapter it plays is a LAWICEL-style one, with python-can's expectations
(``can/interfaces/slcan.py``): every command line ends in ``\\r``; a command is
answered ``\\r`` (OK) or ``\\a`` (error); ``V``/``v``/``N``/``F`` answer with their value;
frames to the host are written ``tIIILDD..\\r``. Frames sent by the host are *not*
acknowledged with ``z\\r`` (python-can neither waits for nor needs it; ``ack_frames=True``
turns it on). Frames flow only while the channel is open (``O``/``L`` .. ``C``); a bitrate
other than 1 Mbit/s (``S8``) means nothing gets through, as on a real bus.

Disconnection: the board holds only the master side, so when the host closes the
port, reading the master fails with EIO. That is *disconnected*, not an error: the
bus drops what the board sends (counted), polls gently, and accepts the next host
that opens the same path (which pyserial's open flushes of stale bytes). The board
keeps running meanwhile; its own 20 ms watchdog deals with the missing commands.

Robustness: input is buffered across partial reads; a line that is not a valid
command (bad hex, wrong length, unknown letter, too long, not ASCII) is counted in
``stats.garbage``, answered ``\\a`` and ignored. IO on the master is nonblocking; waiting
uses ``select`` with a timeout, never a busy loop.
"""

from __future__ import annotations

import errno
import os
import select
import termios
import time
import tty
from collections import Counter, deque
from dataclasses import dataclass

import can

OK = b"\r"
ERROR = b"\a"
MAX_LINE = 64
"""Longer than any slcan command (an 8-byte extended frame is 27 characters)."""
BITRATE_CODES = {
    "S0": 10_000,
    "S1": 20_000,
    "S2": 50_000,
    "S3": 100_000,
    "S4": 125_000,
    "S5": 250_000,
    "S6": 500_000,
    "S7": 750_000,
    "S8": 1_000_000,
    "S9": 83_300,
}
BUS_BITRATE = 1_000_000
"""The walker's CAN bus runs at 1 Mbit/s (DESIGN.md section 3)."""
DISCONNECTED_POLL_S = 0.02
"""While no host holds the port, how often a blocking ``recv`` looks again."""


class PtySlcanPort:
    """A pseudo-terminal pair: the board keeps the master, the host opens ``path``.

    The slave is set to raw mode (no echo, no CR/NL translation) and then closed, so
    that the master sees EIO exactly when no host has the port open.
    """

    def __init__(self) -> None:
        master, slave = os.openpty()
        try:
            tty.setraw(slave, termios.TCSANOW)
            self.path: str = os.ttyname(slave)
        finally:
            os.close(slave)
        os.set_blocking(master, False)
        self.fd: int | None = master

    def fileno(self) -> int:
        if self.fd is None:
            raise ValueError("port closed")
        return self.fd

    def read(self) -> bytes | None:
        """What the host wrote (b"" if nothing yet); None when no host has the port open."""
        try:
            return os.read(self.fileno(), 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:
                return None
            raise

    def write(self, data: bytes) -> int | None:
        """Bytes written (0 if the host's buffer is full); None when no host is there."""
        try:
            return os.write(self.fileno(), data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return None
            raise

    def wait_readable(self, timeout_s: float | None) -> bool:
        r, _, _ = select.select([self.fileno()], [], [], timeout_s)
        return bool(r)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> PtySlcanPort:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class SlcanStats:
    rx_frames: int = 0
    """Frames from the host delivered to the board."""
    tx_frames: int = 0
    """Frames written to the host."""
    tx_dropped: int = 0
    """Frames the board sent while no host had the channel open (or at a wrong bitrate)."""
    tx_overflow: int = 0
    """Frames dropped because the host did not read its port fast enough."""
    rx_closed: int = 0
    """Frames the host sent while the channel was closed (answered with an error)."""
    garbage: int = 0
    """Lines that were not slcan commands (answered with an error, ignored)."""
    commands: int = 0
    """Other commands (open, close, bitrate, version...)."""
    connects: int = 0
    disconnects: int = 0


class SlcanBoardBus(can.BusABC):
    """A python-can bus whose other end is a host speaking slcan on ``port``."""

    def __init__(
        self,
        port: PtySlcanPort,
        *,
        ack_frames: bool = False,
        max_backlog: int = 4096,
        serial_number: str = "WB01",
        **kwargs,
    ) -> None:
        self.port = port
        self.ack_frames = ack_frames
        self.max_backlog = max_backlog
        self.serial_number = serial_number
        self.stats = SlcanStats()
        self.channel_info = f"slcan board side of {port.path}"
        self.connected = False
        self.is_open = False
        self.listen_only = False
        self.bitrate: int | None = BUS_BITRATE
        self._inbuf = bytearray()
        self._outbuf = bytearray()
        self._rx: deque[can.Message] = deque()
        self.tx_by_id: Counter[int] = Counter()
        """Frames written to the host, per arbitration id."""
        super().__init__(channel=port.path, **kwargs)

    # --- python-can bus surface --------------------------------------------------------

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._rx:
            self.poll()
        if not self._rx and timeout != 0:
            if self.connected:
                if self.port.wait_readable(timeout):
                    self.poll()
            else:
                time.sleep(
                    DISCONNECTED_POLL_S if timeout is None else min(timeout, DISCONNECTED_POLL_S)
                )
                self.poll()
        return (self._rx.popleft() if self._rx else None), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Write ``msg`` to the host; dropped (and counted) when no host is listening."""
        self.poll()
        if not self._passing():
            self.stats.tx_dropped += 1
            return
        line = _format(msg)
        self._flush_out()
        if len(self._outbuf) + len(line) > self.max_backlog:
            self.stats.tx_overflow += 1
            return
        self._outbuf += line
        self.stats.tx_frames += 1
        self.tx_by_id[msg.arbitration_id] += 1
        self._flush_out()

    def shutdown(self) -> None:
        super().shutdown()
        self.port.close()

    def sent_by_name(self) -> dict[str, int]:
        """``tx_by_id`` with the DBC's frame names (hex ids for frames it does not know)."""
        from drivers.codec import default_codec

        db = default_codec().database
        out = {}
        for fid, n in self.tx_by_id.items():
            try:
                out[db.get_message_by_frame_id(fid).name] = n
            except KeyError:
                out[f"{fid:#05x}"] = n
        return out

    # --- link --------------------------------------------------------------------------

    def _passing(self) -> bool:
        return self.connected and self.is_open and self.bitrate == BUS_BITRATE

    def poll(self) -> None:
        """Read what the host has written (never blocks) and act on every whole line."""
        if self.port.fd is None:
            return
        while True:
            data = self.port.read()
            if data is None:
                self._set_connected(False)
                return
            self._set_connected(True)
            if not data:
                return
            self._inbuf += data
            self._parse()

    def _set_connected(self, connected: bool) -> None:
        if connected == self.connected:
            return
        self.connected = connected
        self.is_open = False
        self.listen_only = False
        self._inbuf.clear()
        self._outbuf.clear()
        if connected:
            self.stats.connects += 1
        else:
            self.stats.disconnects += 1

    def _reply(self, data: bytes) -> None:
        if self.connected:
            self._outbuf += data
            self._flush_out()

    def _flush_out(self) -> None:
        while self._outbuf:
            n = self.port.write(bytes(self._outbuf))
            if n is None:
                self._set_connected(False)
                return
            if n == 0:
                return
            del self._outbuf[:n]

    # --- slcan ---------------------------------------------------------------------------

    def _parse(self) -> None:
        buf = self._inbuf
        while True:
            ends = [i for i in (buf.find(b"\r"), buf.find(b"\n")) if i >= 0]
            if not ends:
                if len(buf) > MAX_LINE:
                    self.stats.garbage += 1
                    buf.clear()
                    self._reply(ERROR)
                return
            end = min(ends)
            line = bytes(buf[:end])
            del buf[: end + 1]
            if line:
                self._line(line)

    def _line(self, raw: bytes) -> None:
        try:
            line = raw.decode("ascii")
        except UnicodeDecodeError:
            line = ""
        kind = line[:1]
        if kind in ("t", "T", "r", "R"):
            self._frame_line(line)
            return
        reply = self._command(line)
        if reply is None:
            self.stats.garbage += 1
            self._reply(ERROR)
        else:
            self.stats.commands += 1
            self._reply(reply)

    def _command(self, line: str) -> bytes | None:
        """The answer to a non-frame command, or None when it is not one."""
        if line in ("O", "L"):
            self.is_open, self.listen_only = True, line == "L"
            return OK
        if line == "C":
            self.is_open = False
            return OK
        if line in BITRATE_CODES:
            if self.is_open:
                return ERROR
            self.bitrate = BITRATE_CODES[line]
            return OK
        if line[:1] == "s" and len(line) == 5 and _is_hex(line[1:]):
            self.bitrate = BUS_BITRATE  # a custom BTR: assume the user got it right
            return OK
        if line in ("Y2", "Y5") or line in ("Z0", "Z1") or line[:1] in ("M", "m", "U", "X", "Q"):
            return OK  # CAN FD data rate, timestamps, acceptance filters...: accepted
        if line == "V":
            return b"V1013\r"
        if line == "v":
            return b"v1013\r"
        if line == "N":
            return f"N{self.serial_number}\r".encode()
        if line == "F":
            overrun = 0x08 if self.stats.tx_overflow else 0
            return f"F{overrun:02X}\r".encode()
        return None

    def _frame_line(self, line: str) -> None:
        msg = _parse_frame(line)
        if msg is None:
            self.stats.garbage += 1
            self._reply(ERROR)
            return
        if not self.is_open or self.listen_only:
            self.stats.rx_closed += 1
            self._reply(ERROR)
            return
        if self.ack_frames:
            self._reply(b"Z\r" if msg.is_extended_id else b"z\r")
        if self.bitrate != BUS_BITRATE:
            return  # sent onto a bus at another bitrate: nobody hears it
        self.stats.rx_frames += 1
        self._rx.append(msg)


def _is_hex(s: str) -> bool:
    return bool(s) and all(c in "0123456789abcdefABCDEF" for c in s)


def _parse_frame(line: str) -> can.Message | None:
    """``tIIILDD..`` / ``TIIIIIIIILDD..`` / ``rIIIL`` / ``RIIIIIIIIL`` -> Message, or None."""
    kind = line[0]
    extended = kind in ("T", "R")
    remote = kind in ("r", "R")
    n_id = 8 if extended else 3
    head = line[1 : 1 + n_id]
    dlc_s = line[1 + n_id : 2 + n_id]
    if len(head) != n_id or not _is_hex(head) or not dlc_s.isdigit():
        return None
    fid, dlc = int(head, 16), int(dlc_s)
    if dlc > 8 or fid > (0x1FFFFFFF if extended else 0x7FF):
        return None
    body = line[2 + n_id :]
    if remote:
        if body:
            return None
        data = b""
    else:
        if len(body) != 2 * dlc or (body and not _is_hex(body)):
            return None
        data = bytes.fromhex(body)
    return can.Message(
        timestamp=time.monotonic(),
        arbitration_id=fid,
        is_extended_id=extended,
        is_remote_frame=remote,
        dlc=dlc,
        data=data,
    )


def _format(msg: can.Message) -> bytes:
    if msg.is_remote_frame:
        head = f"R{msg.arbitration_id:08X}" if msg.is_extended_id else f"r{msg.arbitration_id:03X}"
        return f"{head}{msg.dlc:d}\r".encode()
    head = f"T{msg.arbitration_id:08X}" if msg.is_extended_id else f"t{msg.arbitration_id:03X}"
    return f"{head}{len(msg.data):d}{bytes(msg.data).hex().upper()}\r".encode()


__all__ = ["PtySlcanPort", "SlcanBoardBus", "SlcanStats"]
