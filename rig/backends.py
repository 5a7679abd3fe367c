"""Where the robot is: the virtual robot in lockstep, or a board on a real CAN interface.

A backend hands the runner a connected ``BoardClient`` and the clock it runs on, per
trial. The virtual backend builds a fresh virtual robot for every trial (it
"reconfigures itself" to the trial's condition, and its randomness is the trial's
seed, so a resumed session replays exactly). A bus backend opens one python-can bus
and one client for the whole session, so that a board reboot between trials is seen
(boot id) and never resumed silently.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
from dataclasses import dataclass
from typing import Protocol as TypingProtocol

import can
import serial
from can.interfaces.slcan import slcanBus

from drivers.board_client import BoardClient
from drivers.clock import Clock, RealClock
from drivers.codec import BoardStateCode
from drivers.plausibility import Plausibility
from drivers.virtual.lockstep import Lockstep, open_lockstep
from rig.errors import EXIT_USAGE, RigError
from rig.protocol import Protocol
from sim_model.params import WalkerParams


class BackendError(RigError):
    """The CAN interface could not be opened (one line: what and what to do); exit status
    EXIT_USAGE when the command line is at fault."""


#: What --backend accepts besides python-can's own interface names.
OWN_BACKENDS = ("virtual", "config")


def check_backend(backend: str, channel: str | None) -> None:
    """Usage errors, before anything is opened or written."""
    if backend == "virtual":
        if channel is not None:
            raise BackendError(
                "--channel is for a real interface; the virtual robot needs none", EXIT_USAGE
            )
        return
    if backend not in OWN_BACKENDS and backend not in can.interfaces.VALID_INTERFACES:
        valid = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise BackendError(
            f"unknown CAN interface {backend!r}: use virtual, config or one of python-can's: "
            f"{valid}",
            EXIT_USAGE,
        )
    if backend != "config" and channel is None:
        raise BackendError(
            f"--backend {backend} needs --channel (e.g. can0, /dev/ttyACM0, PCAN_USBBUS1)",
            EXIT_USAGE,
        )


@dataclass
class Link:
    client: BoardClient
    clock: Clock
    lockstep: Lockstep | None = None


class Backend(TypingProtocol):
    simulated: bool
    description: str

    def open_trial(self, params: WalkerParams, seed: int) -> Link: ...

    def close_trial(self, link: Link) -> None: ...

    def close(self, disarm: bool = True) -> None: ...


#: The host's silence rules (DESIGN.md section 3): no board frame for 50 ms, no
#: HEARTBEAT for 150 ms. ``rig run --silence-ms`` raises them for a host that stalls.
SILENCE_S = 0.050
#: The silence rule on a pseudo-terminal: the board behind it is a program (``rig
#: virtual-board``), a simulation on a host that is not real-time, which stalls for tens
#: of milliseconds now and then. It matches the virtual board's own tolerant watchdog.
SIMULATED_SILENCE_S = 0.25


def is_pseudo_terminal(channel: str | None) -> bool:
    """A pty slave (``/dev/pts/N``): a program on this machine, never a USB adapter."""
    return bool(channel) and str(channel).startswith("/dev/pts/")


def default_silence_s(backend: str, channel: str | None) -> float:
    """The design's 50 ms for real hardware; tolerant for a board behind a pty."""
    return SIMULATED_SILENCE_S if is_pseudo_terminal(channel) else SILENCE_S


def _client(bus: can.BusABC, clock: Clock, params: WalkerParams, protocol: Protocol, sid: int,
            silence_s: float = SILENCE_S) -> BoardClient:  # fmt: skip
    return BoardClient(
        bus,
        clock,
        rate_hz=protocol.controller.rate_hz,
        stroke_m=(params.l_2min_m, params.l_2max_m),
        session_id=sid,
        silence_timeout_s=silence_s,
        heartbeat_timeout_s=3 * silence_s,
        # a control command is re-sent until confirmed: allow a few heartbeats' silence
        confirm_timeout_s=max(0.5, 4 * silence_s),
        plausibility=Plausibility.of(params),
    )


class VirtualBackend:
    simulated = True
    description = "virtual robot (in-process lockstep)"

    def __init__(self, protocol: Protocol, session_id: int = 0) -> None:
        self.protocol = protocol
        self.session_id = session_id

    def open_trial(self, params: WalkerParams, seed: int) -> Link:
        p = self.protocol
        ls = open_lockstep(params, realism=p.realism, faults=p.faults, launch=p.launch, seed=seed,
                           truth=p.truth)  # fmt: skip
        client = _client(ls.host_bus, ls.clock, params, p, self.session_id)
        client.connect(timeout_s=1.0)
        return Link(client, ls.clock, ls)

    def close_trial(self, link: Link) -> None:
        link.client.close()
        if link.lockstep is not None:
            link.lockstep.close()

    def close(self, disarm: bool = True) -> None:
        pass


_LINE_END = re.compile(rb"[\r\a]")
"""What ends an slcan line: OK (or a frame) and error."""


class SlcanBus(slcanBus):
    """python-can's slcan interface, with three of its failures fixed for a host that is
    not real-time:

    - a send times out only when the adapter takes no byte for the send's timeout
      (pyserial's ``write`` also raises once that much time has passed during a write
      that succeeded, e.g. while the thread waited for the GIL: a frame sent counted as a
      ``bus_error``);
    - what the port holds is read at once, not a byte per system call;
    - a byte that is not ASCII from the adapter fails that one read, not every read
      after it (python-can keeps the line it could not decode in its buffer).
    """

    def _write(self, string: str) -> None:
        port = self.serialPortOrig
        fd = getattr(port, "fd", None)
        if fd is None:  # not a POSIX serial port: pyserial's own write
            super()._write(string)
            return
        data = memoryview(string.encode() + self.LINE_TERMINATOR)
        timeout = port.write_timeout
        with can.exceptions.error_check("Could not write to serial device"):
            while data:
                with contextlib.suppress(BlockingIOError, InterruptedError):
                    data = data[os.write(fd, data) :]
                if data and not select.select([], [fd], [], timeout)[1]:
                    raise TimeoutError(f"the adapter took no byte for {timeout} s")

    def _read(self, timeout: float | None) -> str | None:
        """The next line (with its ``\\r`` or ``\\a``), or None after ``timeout``. What the
        port holds is read at once (python-can reads a byte per system call, and a host
        that receives 1000 frames/s that way falls behind the board by up to a second);
        a line that is not text fails this read only."""
        deadline = serial.Timeout(timeout)
        port = self.serialPortOrig
        buf = self._buffer
        with can.exceptions.error_check("Could not read from serial device"):
            while True:
                if m := _LINE_END.search(buf):
                    line = bytes(buf[: m.end()])
                    del buf[: m.end()]
                    return line.decode()
                new = port.read(max(1, port.in_waiting))  # waits up to the port's timeout
                if new:
                    buf.extend(new)
                elif deadline.expired():
                    return None


def open_bus(backend: str, channel: str | None, bitrate: int) -> can.BusABC:
    """A python-can bus. ``config`` uses python-can's own configuration (~/.canrc,
    ~/can.conf, /etc/can.conf, or CAN_INTERFACE/CAN_CHANNEL); ``slcan`` on a
    pseudo-terminal skips the 2 s wait python-can makes for adapters that reset when
    their port opens."""
    kw: dict = {"bitrate": bitrate}
    try:
        if backend == "config":
            try:
                configured = bool(can.util.load_config().get("interface"))
            except can.CanInterfaceNotImplementedError:
                configured = False
            if not configured:
                raise BackendError(
                    "--backend config: no python-can configuration found; set CAN_INTERFACE "
                    "and CAN_CHANNEL, or write an interface and channel into ~/.canrc "
                    "(or ~/can.conf, /etc/can.conf)"
                )
            return can.Bus(channel=channel, **kw) if channel else can.Bus(**kw)
        check_backend(backend, channel)
        if backend == "slcan":
            if is_pseudo_terminal(channel):
                kw["sleep_after_open"] = 0
            return SlcanBus(channel, **kw)
        return can.Bus(interface=backend, channel=channel, **kw)
    except BackendError:
        raise
    except (can.CanError, OSError, ValueError, ImportError) as e:
        raise BackendError(
            f"cannot open CAN interface {backend!r} channel {channel!r}: {e}; "
            "check the adapter is plugged in, the channel name and the bitrate"
        ) from None


class BusBackend:
    simulated = False

    def __init__(self, protocol: Protocol, backend: str, channel: str | None, bitrate: int,
                 session_id: int = 0, silence_s: float = SILENCE_S) -> None:  # fmt: skip
        self.protocol = protocol
        self.silence_s = silence_s
        self.description = f"{backend} {channel or ''}".strip()
        self.bus = open_bus(backend, channel, bitrate)
        self.clock = RealClock()
        self.client: BoardClient | None = None
        self.session_id = session_id

    def open_trial(self, params: WalkerParams, seed: int) -> Link:
        """The session's client; BoardError while no board has answered (each trial
        tries again: the operator may have powered it meanwhile)."""
        if self.client is None:
            self.client = _client(
                self.bus, self.clock, params, self.protocol, self.session_id, self.silence_s
            )
        self.client.stroke_m = (params.l_2min_m, params.l_2max_m)
        self.client.plausibility = Plausibility.of(params)
        if self.client.heartbeat is None:
            self.client.connect(timeout_s=max(1.0, 4 * self.silence_s))
        return Link(self.client, self.clock)

    def close_trial(self, link: Link) -> None:
        pass

    def close(self, disarm: bool = True) -> None:
        """End the session; never raises. DISARM (the operator has the robot) only when
        asked, with no fault, and once the board has been held a while: never a robot
        that may still be walking. Otherwise the stream stops and the board's watchdog
        holds the legs."""
        c = self.client
        if c is not None:
            try:
                if disarm and c.fault is None and c.engaged and c.holding_confirmed():
                    c.disarm()
                    c.wait_for(lambda: c.board_in(BoardStateCode.IDLE), c.confirm_timeout_s)
            finally:
                c.close()
        with contextlib.suppress(Exception):  # an adapter already gone
            self.bus.shutdown()


def make_backend(
    protocol: Protocol,
    backend: str,
    channel: str | None,
    bitrate: int,
    session_id: int = 0,
    silence_s: float = SILENCE_S,
) -> Backend:
    if backend == "virtual":
        return VirtualBackend(protocol, session_id)
    return BusBackend(protocol, backend, channel, bitrate, session_id, silence_s)
