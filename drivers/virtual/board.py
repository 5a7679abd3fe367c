"""The virtual walker board: a peer on the CAN bus that speaks exactly the real board's frames.

Each ``tick(t)`` is one period of the board's firmware loop (1 kHz by default):

1. frames from the host whose (latency-delayed) arrival time has come are checked by
   the same codec a host uses (a bad CRC or counter is counted and ignored) and acted
   on: ARM / DISARM / RESET_FAULTS / E-STOP, and HOST_CMD setpoints;
2. the state machine: BOOT -> IDLE -> ARMED -> TRACKING, FAULT (latched bits, needs
   RESET_FAULTS) and ESTOP; the 20 ms command watchdog drops to HOLD and latches
   CMD_TIMEOUT; scheduled faults (``FaultPlan``) happen;
3. sensors are read (with noise) and sent: BOARD_STATE and LEG_ANGLES every period,
   HEARTBEAT every 50 ms, HEEL_STRIKE when a heel switch has been closed for the
   debounce time (timestamped at its first closing edge);
4. the actuator loop computes eqs. 14-20 at the measured state for the host's
   setpoints (``sim_model.dynamics.board_force``), passes the forces through the
   actuators' bandwidth and limit, and the plant advances one period under them.

The robot is launched (released by the operator) by the first TRACK command after
ARM, from a state drawn from the launch distribution around the condition's launch
centre (``sim_model.montecarlo.launch_centre``), on leg 1. Frames to the host go
through a delay line that adds the CAN latency and the injected faults.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import can
import numpy as np

from drivers.codec import (
    BoardState,
    BoardStateCode,
    Command,
    Decoded,
    FaultBits,
    FrameDecoder,
    Heartbeat,
    HeelStrike,
    HostCmd,
    HostCtrl,
    HostEstop,
    LegAngles,
    Mode,
    WalkerCodec,
    default_codec,
)
from drivers.virtual.faults import FaultPlan
from drivers.virtual.plant import Plant, board_actuation
from drivers.virtual.realism import Realism
from drivers.virtual.truth import VirtualTruth
from sim_model.launch import SPREADS, LaunchDistribution
from sim_model.montecarlo import launch_centre
from sim_model.params import P_UMAX, WalkerParams

BOOT_S = 0.05
"""Time from power-on (or reset) to IDLE."""
STROKE_MARGIN_M = 0.005
"""Beyond the stroke by this much, the board latches STROKE_LIMIT."""


@dataclass
class _Switch:
    """One heel microswitch: closed at ``t_close_s``; confirmed after the debounce."""

    first_edge_s: float
    confirm_s: float


class VirtualBoard:
    def __init__(
        self,
        bus: can.BusABC,
        params: WalkerParams,
        *,
        realism: Realism | None = None,
        faults: FaultPlan | None = None,
        launch: LaunchDistribution | None = None,
        seed: int = 0,
        codec: WalkerCodec | None = None,
        truth: VirtualTruth | None = None,
    ) -> None:
        """``params``: the walker the board's firmware is set up for (the nominal one, as
        the host and the model know it); ``truth``: how the robot itself differs from it
        (its mechanics, its operator's launch, the floor), unseen by the host."""
        self.bus = bus
        self.params = params
        self.truth = truth or VirtualTruth()
        self.realism = realism or Realism()
        self.faults = faults or FaultPlan()
        self.launch_distribution = self.truth.launch or launch or SPREADS["nominal"]
        seq = np.random.SeedSequence(seed)
        board_seq, noise_seq = seq.spawn(2)
        self.rng = np.random.default_rng(board_seq)
        """Launches, boot ids and faults."""
        self._noise_rng = np.random.default_rng(noise_seq)
        """Sensor noise, drawn in blocks (its own stream, so blocks change no other draw)."""
        self._noise_block = np.empty((0, 2, 4))
        self._noise_i = 0
        self.codec = codec or default_codec()
        self.decoder = FrameDecoder(self.codec)
        self.dt = self.realism.control_period_s
        self._state_every = max(1, round(self.realism.state_period_s / self.dt))
        self._periods = 0
        self.plant_params = self.truth.apply(params)
        """The robot's true mechanics: the plant's, and the launch centre's."""
        self.plant = Plant(
            self.plant_params,
            rtol=self.realism.integrator_rtol,
            disturbance=self.truth.disturbance,
            rng=np.random.default_rng(seq.spawn(1)[0]),
        )
        self._p_ctrl = params.to_array()
        self._p_ctrl[P_UMAX] = 1e300
        bw = self.realism.actuator_bandwidth_hz
        self._alpha = 1.0 if math.isinf(bw) else 1.0 - math.exp(-2 * math.pi * bw * self.dt)
        r = self.realism
        noise = (r.length_noise_m, r.length_noise_m * 25.0, r.angle_noise_rad, r.rate_noise_rad_s)
        self._noise = np.array(noise) if any(noise) else None
        """1-sigma noise of (l, l', theta, theta'); the length rate is the encoder's filtered
        derivative, hence 25/s times the length noise."""
        self._force_limit = self.realism.force_limit_n
        f = self.faults
        self._faulty = bool(f.drop or f.delay or f.corrupt or f.duplicate)
        self._t_created: float | None = None
        self._outbox: list[tuple[float, int, int, bytes]] = []
        self._inbox: list[tuple[float, int, int, bytes, bool]] = []
        self._seq = 0
        self._counters: dict[type, int] = {}
        self.frames_dropped = 0
        self.foreign_commands = 0
        """HOST_CTRL frames ignored because they came from another session while armed."""
        self._reset_done = False
        self._boot(0.0)

    # --- board lifecycle -------------------------------------------------------------

    def _boot(self, t: float) -> None:
        self.boot_id = int(self.rng.integers(0, 256))
        self._boot_t = t
        self.state = BoardStateCode.BOOT
        self.fault_bits = FaultBits.NONE
        self.session_id: int | None = None
        self._cmd: HostCmd | None = None
        self._prev_cmd: HostCmd | None = None
        self._last_cmd_t = -math.inf
        self._hold_l: np.ndarray | None = None
        self._u = np.zeros(2)
        self._next_hb = t
        self._switches: dict[int, _Switch] = {}
        self._spurious: list[tuple[float, int]] = []
        self._event_count = 0
        self._a_ff = 0.0
        self.plant.hold_pose()

    def uptime_s(self, t: float) -> float:
        """The board's own clock: it restarts at a reboot and drifts."""
        base = 0.0 if self._reset_done else self.realism.clock_offset_s
        return base + (t - self._boot_t) * (1.0 + self.realism.clock_drift_ppm * 1e-6)

    # --- one period --------------------------------------------------------------------

    def tick(self, t: float) -> None:
        if self._t_created is None:
            self._t_created = t
            self._boot_t = t
            self._next_hb = t
        rel = t - self._t_created
        f = self.faults
        bus_off = rel >= f.bus_off_at_s
        if not bus_off:
            self._receive(t)
        else:
            self._inbox.clear()
        if rel >= f.reset_at_s and not self._reset_done:
            self._reset_done = True
            self._boot(t)
        if rel >= f.fault_at_s and not self.fault_bits & FaultBits.OVERCURRENT:
            self._latch(FaultBits.OVERCURRENT)
        self._process_inbox(t)
        self._legs = self.plant.legs()
        self._state_machine(t)
        self._sense_and_report(t)
        self._actuate(t)
        self._flush_outbox(t, bus_off or rel >= f.silent_at_s)

    # --- receive -----------------------------------------------------------------------

    def _receive(self, t: float) -> None:
        lat = self.realism.can_latency_s
        while True:
            msg = self.bus.recv(0.0)
            if msg is None:
                return
            data = bytes(msg.data)
            deliveries = self._faulted(t + lat, data) if self._faulty else ((t + lat, data),)
            for arrival, d in deliveries:
                self._seq += 1
                heapq.heappush(
                    self._inbox, (arrival, self._seq, msg.arbitration_id, d, msg.is_extended_id)
                )

    def _process_inbox(self, t: float) -> None:
        while self._inbox and self._inbox[0][0] <= t + 1e-12:
            _, _, fid, data, ext = heapq.heappop(self._inbox)
            r = self.decoder.decode(fid, data, ext)
            if isinstance(r, Decoded):
                self._on_frame(r.value, t)

    def _on_frame(self, v, t: float) -> None:
        S = BoardStateCode
        if isinstance(v, HostEstop):
            self.state = S.ESTOP
            self._freeze_setpoints()
        elif isinstance(v, HostCtrl):
            armed = self.state in (S.ARMED, S.TRACKING)
            if armed and v.session_id != self.session_id:
                self.foreign_commands += 1  # another host's session: not ours to obey
                return
            if v.command == Command.ARM and self.state == S.IDLE:
                self.state = S.ARMED
                self.session_id = v.session_id
                self._cmd = self._prev_cmd = None  # stale setpoints flushed
                self._last_cmd_t = t
            elif v.command == Command.DISARM and self.state in (S.ARMED, S.TRACKING):
                self.state = S.IDLE
                self.plant.hold_pose()  # the operator catches the robot
            elif v.command == Command.RESET_FAULTS and self.state in (S.FAULT, S.ESTOP, S.IDLE):
                self.fault_bits = FaultBits.NONE
                if self.state != S.IDLE:
                    self.state = S.IDLE
                    self.plant.hold_pose()
        elif isinstance(v, HostCmd) and self.state in (S.ARMED, S.TRACKING):
            self._last_cmd_t = t
            self._prev_cmd, self._cmd = self._cmd, v
            if self.state == S.ARMED and v.mode == Mode.TRACK:
                self.state = S.TRACKING
                self._launch(v)

    def _launch(self, cmd: HostCmd) -> None:
        centre = launch_centre(self.plant_params)
        start = self.launch_distribution.sample(centre, self.rng)
        self.plant.launch(start, stance=cmd.stance_leg)
        self._u[:] = 0.0

    # --- state machine ---------------------------------------------------------------

    def _state_machine(self, t: float) -> None:
        S = BoardStateCode
        if self.state == S.BOOT and t - self._boot_t >= BOOT_S:
            self.state = S.IDLE
        if self.state in (S.ARMED, S.TRACKING) and t - self._last_cmd_t > self.realism.watchdog_s:
            self._latch(FaultBits.CMD_TIMEOUT)
        if self.plant.walking:
            lo = self.params.l_2min_m - STROKE_MARGIN_M
            hi = self.params.l_2max_m + STROKE_MARGIN_M
            l1, l2 = self._legs[0, 0], self._legs[1, 0]
            if not (lo <= l1 <= hi and lo <= l2 <= hi):
                self._latch(FaultBits.STROKE_LIMIT)

    def _latch(self, bit: FaultBits) -> None:
        self.fault_bits |= bit
        if self.state != BoardStateCode.ESTOP:
            self.state = BoardStateCode.FAULT
        self._freeze_setpoints()

    def _freeze_setpoints(self) -> None:
        """HOLD: keep the lengths the legs have now."""
        if self._hold_l is None or self.state not in (BoardStateCode.FAULT, BoardStateCode.ESTOP):
            self._hold_l = self.plant.legs()[:, 0].copy()

    # --- sensors and reports -----------------------------------------------------------

    def _sense_and_report(self, t: float) -> None:
        r = self.realism
        m = self._legs
        if self._noise is not None:
            if self._noise_i >= len(self._noise_block):
                self._noise_block = self._noise * self._noise_rng.standard_normal((1024, 2, 4))
                self._noise_i = 0
            m = m + self._noise_block[self._noise_i]
            self._noise_i += 1
        self._measured = m
        self._periods += 1
        if self._periods >= self._state_every:
            self._periods = 0
            (l1, _, th1, w1), (l2, _, th2, w2) = m.tolist()
            u1, u2 = self._u.tolist()
            self._send_values(t, BoardState, (l1, l2, th2 - th1, u1, u2))
            self._send_values(t, LegAngles, (th1, th2, w1, w2))
        if t >= self._next_hb:
            self._next_hb += r.heartbeat_period_s
            if t - self._t_created < self.faults.heartbeat_loss_at_s:
                uptime_ms = int(self.uptime_s(t) * 1e3) % (1 << 32)
                self._send(t, Heartbeat(self.state, self.fault_bits, self.boot_id, uptime_ms))
        for foot in list(self._switches):
            sw = self._switches[foot]
            if t >= sw.confirm_s:
                del self._switches[foot]
                self._report_strike(t, foot, sw.first_edge_s)
        while self._spurious and self._spurious[0][0] <= t:
            t_edge, foot = self._spurious.pop(0)
            self._report_strike(t, foot, t_edge)

    def _report_strike(self, t: float, foot: int, t_edge: float) -> None:
        self._event_count = (self._event_count + 1) % 256
        ts_us = int(round(self.uptime_s(t_edge) * 1e6)) % (1 << 32)
        self._send(t, HeelStrike(foot, ts_us, self._event_count))

    def _on_strike(self, t_edge: float, foot: int) -> None:
        """The plant's foot landed: the switch closes, bounces, and is debounced."""
        r, f = self.realism, self.faults
        if f.stuck_switch == foot + 1:
            return
        last_close = t_edge + r.switch_bounces * 2 * r.switch_bounce_s
        self._switches[foot] = _Switch(t_edge, last_close + r.switch_debounce_s)
        for k in range(f.bounce):
            t_spur = t_edge + (k + 1) * f.bounce_after_s
            self._spurious.append((t_spur + r.switch_debounce_s, foot))
            self._spurious.sort()

    # --- actuators -----------------------------------------------------------------------

    def _actuate(self, t: float) -> None:
        S = BoardStateCode
        plant = self.plant
        u = self._u
        if not plant.walking:
            u[:] = 0.0
            plant.advance(self.dt, u)
            return
        cmd = self._cmd
        passive = False
        if self.state in (S.FAULT, S.ESTOP) or (cmd is not None and cmd.mode == Mode.HOLD):
            if self._hold_l is None:
                self._hold_l = self._legs[:, 0].copy()
            ld = (float(self._hold_l[0]), float(self._hold_l[1]))
            vd = ad = (0.0, 0.0)
        elif cmd is None or cmd.mode == Mode.IDLE:
            passive = True
            ld = vd = ad = (0.0, 0.0)
        else:
            self._hold_l = None
            ld = (cmd.l1_d_m, cmd.l2_d_m)
            v = [0.0, 0.0]
            a = [0.0, 0.0]
            sw = 1 - cmd.stance_leg
            v[sw] = cmd.swing_vel_ff_m_s
            prev = self._prev_cmd
            if prev is not None and prev.stance_leg == cmd.stance_leg and prev.mode == Mode.TRACK:
                # the board differentiates what the host does not send: the stance leg's
                # rate, and the swing leg's acceleration (smoothed)
                st = cmd.stance_leg
                v[st] = (ld[st] - (prev.l1_d_m, prev.l2_d_m)[st]) / self.dt
                acc = (cmd.swing_vel_ff_m_s - prev.swing_vel_ff_m_s) / self.dt
                self._a_ff += 0.5 * (acc - self._a_ff)
            else:
                self._a_ff = 0.0
            a[sw] = self._a_ff
            vd, ad = (v[0], v[1]), (a[0], a[1])
        board_actuation(
            plant.y, plant.stance, self._measured, ld, vd, ad, self._p_ctrl,
            u, self._alpha, self._force_limit, passive,
        )  # fmt: skip
        t_plant = plant.t
        for ev in plant.advance(self.dt, u):
            if ev.kind == "strike":
                self._on_strike(t + (ev.t_s - t_plant), ev.foot)

    # --- transmit ------------------------------------------------------------------------

    def _send(self, t: float, frame) -> None:
        fid, data = self.codec.encode(frame, self._next_counter(type(frame)))
        self._enqueue(t, fid, data)

    def _send_values(self, t: float, cls: type, values: tuple) -> None:
        """``_send(t, cls(*values))`` without building the frame (two a period)."""
        fid, data = self.codec.encode_values(cls, values, self._next_counter(cls))
        self._enqueue(t, fid, data)

    def _next_counter(self, cls: type) -> int:
        c = self._counters.get(cls, 0)
        self._counters[cls] = (c + 1) % 16
        return c

    def _enqueue(self, t: float, fid: int, data: bytes) -> None:
        """Into the delay line: arrives after the latency, through the faults if any."""
        arrival = t + self.realism.can_latency_s
        deliveries = self._faulted(arrival, data) if self._faulty else ((arrival, data),)
        for when, d in deliveries:
            self._seq += 1
            heapq.heappush(self._outbox, (when, self._seq, fid, d))

    def _faulted(self, arrival: float, data: bytes) -> list[tuple[float, bytes]]:
        """Apply the fault plan's per-frame faults to one frame: 0, 1 or 2 deliveries.
        Called only when the plan has per-frame faults (``self._faulty``)."""
        f = self.faults
        u = self.rng.random(4)
        if u[0] < f.drop:
            self.frames_dropped += 1
            return []
        if u[1] < f.delay:
            arrival += f.delay_s
        if u[2] < f.corrupt and data:
            bit = int(self.rng.integers(0, 8 * len(data)))
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            data = bytes(b)
        out = [(arrival, data)]
        if u[3] < f.duplicate:
            out.append((arrival, data))
        return out

    def _flush_outbox(self, t: float, mute: bool) -> None:
        while self._outbox and self._outbox[0][0] <= t + 1e-12:
            arrival, _, fid, data = heapq.heappop(self._outbox)
            if mute:
                continue
            msg = can.Message(
                arbitration_id=fid, data=data, is_extended_id=False, timestamp=arrival
            )
            self.bus.send(msg)
