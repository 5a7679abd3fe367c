"""BoardClient against the virtual robot in lockstep: walking, determinism, and every
safety rule triggered by its fault, ending in the safe state with the right reason."""

from __future__ import annotations

import math
import threading
import time

import can
import numpy as np
import pytest

from drivers.board_client import BoardClient, BoardError, Setpoint
from drivers.clock import RealClock
from drivers.codec import BoardStateCode, FaultBits, Heartbeat, HostEstop, Mode, default_codec
from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from sim_model.hybrid import simulate
from sim_model.montecarlo import launch_centre
from sim_model.params import MODEL2

S = BoardStateCode


# --- walking -------------------------------------------------------------------------


def test_walking_trial_matches_the_model_within_2_ms(rig_factory) -> None:
    """Noise and faults off: board-timestamped step periods equal the model's own steps."""
    rig = rig_factory()
    rig.arm_and_launch()
    assert rig.until(lambda: len(rig.accepted) >= 12, 8.0), rig.client.fault
    assert rig.client.fault is None and rig.board.plant.walking
    board_t = np.array([ev.t_board_s for ev in rig.accepted])
    periods = np.diff(board_t)
    model = simulate(MODEL2, launch_centre(MODEL2), 12)
    assert model.failure is None
    model_periods = np.array([s.period_s for s in model.steps])[1:12]
    err = np.abs(periods - model_periods)
    assert err.max() < 2e-3, err
    # and the first step, timed from the launch, too
    first = rig.accepted[0].t_host_s - rig.ctl.launch_s
    assert abs(first - model.steps[0].period_s) < 3e-3


def test_heel_strike_host_times_are_board_accurate(rig_factory) -> None:
    """The clock fit maps board timestamps (drifting 40 ppm, offset) onto host time."""
    rig = rig_factory(realism=Realism.ideal().replace(clock_drift_ppm=40.0, can_latency_s=2e-4))
    truth: list[float] = []
    orig = rig.board._on_strike

    def spy(t_edge: float, foot: int) -> None:
        truth.append(t_edge)
        orig(t_edge, foot)

    rig.board._on_strike = spy
    rig.arm_and_launch()
    assert rig.until(lambda: len(rig.accepted) >= 6, 5.0)
    mapped = np.array([ev.t_host_s for ev in rig.accepted[:6]])
    rx = np.array([ev.t_rx_s for ev in rig.accepted[:6]])
    # mapped times carry the mean transport delay (one tick in lockstep), not the debounce
    assert np.all(np.abs(mapped - np.array(truth[:6])) < 1.5e-3)
    assert np.all(rx - np.array(truth[:6]) > 2e-3)  # arrival is later: debounce + bounce


def test_same_seed_same_frames_byte_for_byte(rig_factory) -> None:
    def frames(seed: int) -> list:
        rig = rig_factory(realism=Realism(), spread="nominal", seed=seed, record=True)
        rig.arm_and_launch()
        rig.run(1.5)
        return rig.frames

    a, b, c = frames(7), frames(7), frames(8)
    assert len(a) > 4000
    assert a == b
    assert a != c


# --- safety rules --------------------------------------------------------------------


def test_board_watchdog_holds_and_latches_when_the_host_stops(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    rig.run(0.1)
    rig.clock.unregister(rig.client)  # the host hangs
    t_hang = rig.clock.now()
    assert rig.until(lambda: rig.board.state == S.FAULT, 0.05)
    assert rig.clock.now() - t_hang <= 0.022
    assert rig.board.fault_bits & FaultBits.CMD_TIMEOUT
    held = rig.board._hold_l.copy()
    rig.clock.sleep(0.05)
    np.testing.assert_array_equal(rig.board._hold_l, held)  # setpoints frozen: HOLD
    rig.clock.register(rig.client)
    assert rig.until(lambda: rig.client.fault is not None, 0.1)
    assert rig.client.fault.reason == "board_fault"
    assert "CMD_TIMEOUT" in rig.client.fault.detail


def test_silent_board_aborts_within_50_ms_and_host_holds(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(silent_at_s=0.3))
    rig.arm_and_launch()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    f = rig.client.fault
    assert f.reason == "board_silent"
    silent_for = f.t_host_s - rig.client._last_rx_s  # since the last valid board frame
    assert 0.050 < silent_for <= 0.051 + 1e-9
    rig.run(0.01)
    assert rig.client.last_command.cmd.mode == Mode.HOLD


def test_lost_heartbeat_is_its_own_abort(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(heartbeat_loss_at_s=0.3))
    rig.arm_and_launch()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "heartbeat_lost"
    rig.run(0.01)
    assert rig.client.last_command.cmd.mode == Mode.HOLD


def test_board_reboot_is_never_resumed_silently(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(reset_at_s=0.4))
    rig.arm_and_launch()
    old = rig.client.boot_id
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "board_rebooted"
    assert rig.board.state in (S.BOOT, S.IDLE) and not rig.board.plant.walking
    rig.run(0.01)
    assert rig.client.last_command.cmd.mode == Mode.HOLD
    with pytest.raises(BoardError, match="board_rebooted"):
        rig.client.arm()
    rig.client.clear_fault()  # the operator accepts the new board
    assert rig.client.boot_id != old
    assert rig.until(lambda: rig.client.heartbeat.state == S.IDLE, 0.2)
    rig.client.arm()
    assert rig.until(lambda: rig.board.state == S.ARMED, 0.05)


def test_latched_fault_needs_reset_faults(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(fault_at_s=0.3))
    rig.arm_and_launch()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "board_fault" and "OVERCURRENT" in rig.client.fault.detail
    # ARM is refused while the fault is latched: the board stays in FAULT
    rig.client.clear_fault()
    rig.client.arm()
    rig.run(0.05)
    assert rig.board.state == S.FAULT
    rig.client.reset_faults()
    assert rig.until(lambda: rig.board.state == S.IDLE, 0.05)
    assert rig.board.fault_bits == FaultBits.NONE


def test_host_estop_latches_on_the_board(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    rig.run(0.1)
    rig.client.estop()
    assert rig.until(lambda: rig.board.state == S.ESTOP, 0.01)
    assert not rig.client.engaged
    rig.run(0.1)
    assert rig.board.state == S.ESTOP  # latched: commands do not clear it
    rig.client.reset_faults()
    assert rig.until(lambda: rig.board.state == S.IDLE, 0.01)


def test_estop_from_elsewhere_on_the_bus_aborts_the_trial(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    other = can.Bus(interface="virtual", channel=rig.ls.host_bus.channel_id)
    try:
        fid, data = default_codec().encode(HostEstop())
        other.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        assert rig.until(lambda: rig.client.fault is not None, 0.2)
        assert rig.client.fault.reason == "board_estop"
    finally:
        other.shutdown()


def test_setpoints_are_clamped_to_the_stroke(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    lo, hi = rig.params.l_2min_m, rig.params.l_2max_m
    rig.client.source = lambda t: Setpoint(Mode.TRACK, 0.9, 0.05, 9.0, 1)
    rig.run(0.01)
    sent = rig.client.last_command
    assert sent.clamped
    assert (sent.cmd.l1_d_m, sent.cmd.l2_d_m, sent.cmd.swing_vel_ff_m_s) == (hi, lo, 3.0)
    cmd = rig.board._cmd
    assert lo - 1e-5 <= cmd.l2_d_m and cmd.l1_d_m <= hi + 1e-5
    assert rig.client.clamped_count >= 10


def test_stale_setpoints_are_flushed_on_re_arm(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    rig.run(0.2)
    rig.client.source = None
    rig.client.set_setpoint(Setpoint(Mode.TRACK, 0.33, 0.33, 0.0, 1))
    rig.run(0.01)
    rig.client.disarm()
    assert rig.until(lambda: rig.board.state == S.IDLE, 0.01)
    rig.client.arm()
    rig.run(0.005)
    assert rig.client.last_command.cmd.mode == Mode.HOLD  # not the stale TRACK 0.33
    assert rig.board.state == S.ARMED  # no TRACK arrived, so no launch either


def test_corrupt_dropped_duplicated_frames_are_counted_never_acted_on(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(corrupt=0.02, drop=0.02, duplicate=0.02), record=True)
    rig.arm_and_launch()
    rig.run(2.0)
    stats = rig.client.decoder.stats
    assert stats["bad_crc"] > 0 and stats["counter_skip"] > 0 and stats["counter_repeat"] > 0
    assert rig.board.decoder.stats["bad_crc"] > 0
    rejected = [f for f in rig.frames if f[1] == "rx" and f[4] != "ok"]
    assert len(rejected) == sum(stats.values())
    bs = rig.client.board_state
    assert 0.25 < bs.l1_m <= 0.5 and 0.25 < bs.l2_m <= 0.5


def test_switch_bounce_is_ignored_by_the_controller(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(bounce=1))
    rig.arm_and_launch()
    assert rig.until(lambda: len(rig.accepted) >= 6, 5.0)
    # a spurious strike of the stance foot is rejected as implausible by the client; one
    # of the swing foot too soon after the last, by the controller
    implausible = rig.client.decoder.stats["implausible_strike"]
    assert implausible + rig.ctl.ignored >= 5
    feet = [ev.foot for ev in rig.accepted]
    assert all(a != b for a, b in zip(feet, feet[1:], strict=False))  # strictly alternating


def test_stuck_switch_never_reports(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(stuck_switch=2))
    rig.arm_and_launch()
    rig.run(1.5)
    assert rig.board.plant.strikes >= 1
    assert not any(ev.foot == 2 for ev in rig.accepted)


def test_bus_off_board_goes_silent_and_holds(rig_factory) -> None:
    rig = rig_factory(faults=FaultPlan(bus_off_at_s=0.3))
    rig.arm_and_launch()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "board_silent"
    rig.run(0.05)
    assert rig.board.state == S.FAULT and rig.board.fault_bits & FaultBits.CMD_TIMEOUT


# --- a bus error in the Notifier thread ---------------------------------------------


class _FailingBus(can.BusABC):
    """A bus whose receive fails after a while, as an unplugged USB adapter does."""

    def __init__(self, fail_after_s: float) -> None:
        super().__init__(channel="failing")
        self._t0 = time.monotonic()
        self.fail_after_s = fail_after_s
        self.sent = 0

    def _recv_internal(self, timeout):
        if time.monotonic() - self._t0 > self.fail_after_s:
            raise can.CanOperationError("adapter unplugged")
        time.sleep(min(timeout or 0.0, 0.005))
        return None, False

    def send(self, msg, timeout=None) -> None:
        self.sent += 1


def test_notifier_bus_error_becomes_an_explicit_fault() -> None:
    bus = _FailingBus(fail_after_s=0.05)
    client = BoardClient(bus, RealClock())
    done = threading.Event()
    try:
        client.start()
        assert client.wait_for(lambda: client.fault is not None, 2.0)
        done.set()
    finally:
        client.close()
        bus.shutdown()
    assert client.fault.reason == "bus_error"
    assert "adapter unplugged" in client.fault.detail
    assert bus.sent > 10  # the command stream ran in its own thread meanwhile


def test_connect_without_a_board_says_what_to_check() -> None:
    bus = can.Bus(interface="virtual", channel="nobody-here", preserve_timestamps=True)
    from drivers.clock import SimClock

    clock = SimClock()
    client = BoardClient(bus, clock)
    try:
        with pytest.raises(BoardError, match="no HEARTBEAT.*adapter"):
            client.connect(timeout_s=0.2)
        assert math.isclose(clock.now(), 0.2, abs_tol=2e-3)
    finally:
        client.close()
        bus.shutdown()


def test_a_board_that_speaks_without_heartbeat_is_heartbeat_lost_not_silent(rig_factory):
    rig = rig_factory(faults=FaultPlan(heartbeat_loss_at_s=0.0))
    with pytest.raises(BoardError, match="valid frames.*no HEARTBEAT") as e:
        rig.client.connect(timeout_s=0.3)
    assert e.value.reason == "heartbeat_lost"


def test_a_reset_is_settled_once_a_heartbeat_after_it_says_the_board_left_estop(
    rig_factory,
) -> None:
    """What the runner waits for before repeating a trial: until then the board's state
    is the one from before the reset, and an ARM would abort at once."""
    rig = rig_factory()
    c = rig.client
    c.connect()
    c.estop()
    assert rig.until(lambda: c.board_in(BoardStateCode.ESTOP), 0.2)
    c.reset_faults()
    assert not c.settled() and c.board_in(BoardStateCode.ESTOP)
    assert rig.until(c.settled, 0.5)
    assert c.board_in(BoardStateCode.IDLE)


def _heartbeats(client: BoardClient, arrivals: list[tuple[float, float]]) -> None:
    """HEARTBEATs of board uptime u (s), each received at host time t: (u, t) pairs."""
    codec = default_codec()
    for i, (u, t) in enumerate(arrivals):
        hb = Heartbeat(BoardStateCode.IDLE, FaultBits.NONE, 7, round(u * 1e3))
        fid, data = codec.encode(hb, i % 16)
        client._on_rx(can.Message(arbitration_id=fid, data=data, is_extended_id=False), t)


def test_a_heartbeat_later_than_the_boards_clock_says_is_link_late() -> None:
    """Frames that arrive ever later (a link, or a host, that falls behind) never go
    quiet, but say what the board did long ago: beyond the silence limit, an abort."""
    bus = can.Bus(interface="virtual", channel="late", preserve_timestamps=True)
    try:
        steady = BoardClient(bus, silence_timeout_s=0.05)
        _heartbeats(steady, [(0.05 * k, 100.0 + 0.05 * k + 0.01 * (k % 3)) for k in range(60)])
        assert steady.fault is None  # a steady latency, however long, and its jitter
        late = BoardClient(bus, silence_timeout_s=0.05)
        ramp = [(0.05 * k, 100.0 + 0.05 * k + max(0.0, 0.02 * (k - 20))) for k in range(40)]
        _heartbeats(late, ramp)
        assert late.fault is not None and late.fault.reason == "link_late", late.fault
        assert 0.05 < late.fault.t_host_s - 100.0 - 0.05 * 23 < 0.2
    finally:
        bus.shutdown()


def test_a_reboot_that_draws_the_same_boot_id_is_still_seen(rig_factory) -> None:
    """The boot id is 8 random bits: 1 reboot in 256 draws the same; the uptime restarts."""
    rig = rig_factory(faults=FaultPlan(reset_at_s=0.4))
    board = rig.board
    same = board.boot_id
    original = board._boot

    def boot_again(t: float) -> None:
        original(t)
        board.boot_id = same

    board._boot = boot_again
    rig.arm_and_launch()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "board_rebooted"
    assert rig.client.heartbeat.boot_id == same


def test_an_unconfirmed_disarm_is_a_fault_not_silence(rig_factory) -> None:
    rig = rig_factory()
    rig.arm_and_launch()
    board = rig.board
    handle = board._on_frame
    board._on_frame = lambda v, t: None if type(v).__name__ == "HostCtrl" else handle(v, t)
    rig.client.disarm()
    assert rig.until(lambda: rig.client.fault is not None, 1.0)
    assert rig.client.fault.reason == "board_unresponsive"
    assert "DISARM" in rig.client.fault.detail


def test_a_failing_setpoint_source_is_a_host_error_in_real_time() -> None:
    bus = can.Bus(interface="virtual", channel="host-error", preserve_timestamps=True)

    def broken(t: float):
        raise ZeroDivisionError("a bug in the controller")

    client = BoardClient(bus, RealClock(), source=broken)
    try:
        client.start()
        client._engaged = True  # as after arm(), without a board on the bus
        assert client.wait_for(lambda: client.fault is not None, 2.0)
        assert client.fault.reason == "host_error" and "ZeroDivisionError" in client.fault.detail
        assert client.wait_for(lambda: client.last_command.cmd.mode == Mode.HOLD, 0.5)
    finally:
        client.close()
        bus.shutdown()


def test_the_board_ignores_another_sessions_control_frames(rig_factory) -> None:
    from drivers.codec import Command, HostCtrl

    rig = rig_factory()
    rig.client.session_id = 41
    rig.arm_and_launch()
    other = can.Bus(interface="virtual", channel=rig.ls.host_bus.channel_id)
    try:
        # in the counter sequence (a frame out of it is rejected before its content matters)
        counter = rig.client._counters["HostCtrl"]
        rig.client._counters["HostCtrl"] = (counter + 1) % 16
        fid, data = default_codec().encode(HostCtrl(Command.DISARM, 42), counter)
        other.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        rig.run(0.05)
        assert rig.board.state == S.TRACKING and rig.board.foreign_commands == 1
        rig.client.disarm()  # its own session's DISARM is obeyed
        assert rig.until(lambda: rig.board.state == S.IDLE, 0.05)
    finally:
        other.shutdown()
