"""CAN health from frames alone: rates against the DBC's, the verdict, heartbeat gaps,
jitter (rig.live.health), fed frame streams built here with known faults."""

from __future__ import annotations

import math

import pytest

from rig.live import health
from rig.live.health import CanHealth, Health, missed_in_gap, p99_jitter_ms, verdict
from rig.records import CanFrame

HEARTBEAT, HOST_CMD, BOARD_STATE, LEG_ANGLES = 0x030, 0x140, 0x160, 0x170


def frames(
    duration_s: float,
    *,
    t0_s: float = 100.0,
    heartbeat_phase_s: float = 0.013,
    heartbeats_dropped: tuple[int, ...] = (),
    rejected_at: tuple[int, ...] = (),
    heartbeats_until_s: float = math.inf,
) -> list[CanFrame]:
    """A clean link at the DBC's rates (1 kHz BOARD_STATE, LEG_ANGLES, HOST_CMD; 20 Hz
    HEARTBEAT starting at ``heartbeat_phase_s``), with the faults asked for: HEARTBEATs
    dropped by index, BOARD_STATEs rejected by index, HEARTBEATs stopped at a time."""
    out = []
    for i in range(int(round(duration_s * 1000))):
        t = t0_s + i * 1e-3
        status = "bad_crc" if i in rejected_at else "ok"
        out.append(CanFrame(t, "rx", BOARD_STATE, bytes(8), status))
        out.append(CanFrame(t, "rx", LEG_ANGLES, bytes(8)))
        out.append(CanFrame(t + 2e-4, "tx", HOST_CMD, bytes(8)))
    k = 0
    while (tb := heartbeat_phase_s + 0.05 * k) < min(duration_s, heartbeats_until_s):
        if k not in heartbeats_dropped:
            out.append(CanFrame(t0_s + tb, "rx", HEARTBEAT, bytes(8)))
        k += 1
    return sorted(out, key=lambda f: f.t_host_s)


def snapshots(fs: list[CanFrame]) -> list[Health]:
    h = CanHealth()
    return [s for f in fs if (s := h.add(f)) is not None]


def test_nominal_rates_are_the_dbcs_cycle_times():
    assert health.nominal_rates_hz() == {
        HEARTBEAT: 20.0,
        HOST_CMD: 1000.0,
        BOARD_STATE: 1000.0,
        LEG_ANGLES: 1000.0,
    }  # HOST_ESTOP, HOST_CTRL and HEEL_STRIKE are events: no nominal rate


@pytest.mark.parametrize("phase_s", [0.0, 0.013, 0.049])
def test_a_clean_link_is_at_its_nominal_rate_whatever_the_heartbeats_phase(phase_s):
    """20 Hz in 0.5 s windows is 10 or 11 heartbeats by phase; periods over their span
    read 20 Hz in every window, so HEARTBEAT sits on 1 with the 1 kHz frames."""
    snaps = snapshots(frames(3.0, heartbeat_phase_s=phase_s))
    assert len(snaps) == 5  # the windows closed by a later frame
    for s in snaps:
        assert set(s.nominal_hz) == {"rx_0x030", "rx_0x160", "rx_0x170", "tx_0x140"}
        for key in s.nominal_hz:
            assert s.fraction(key) == pytest.approx(1.0, abs=1e-9), key
        v = verdict(s)
        assert v.ok and v.slow == []
        assert v.text == "CAN OK: 0 rejected, 0 heartbeats missed"
        assert s.jitter_p99_ms == 0.0  # exact 1 ms periods: float noise is not jitter
        assert s.heartbeat_gap_ms == pytest.approx(50.0)


def test_a_rejected_frame_turns_the_verdict_to_fault_for_the_rest_of_the_trial():
    fs = frames(3.0, rejected_at=(700,))
    h = CanHealth()
    snaps = [s for f in fs if (s := h.add(f)) is not None]
    assert [verdict(s).ok for s in snaps] == [True, False, False, False, False]
    assert snaps[-1].rejected == {"bad_crc": 1}
    assert verdict(snaps[-1]).text == "CAN FAULT: 1 rejected (bad_crc 1), 0 heartbeats missed"
    # the rejected frame is not counted as received: 499 BOARD_STATEs in that window
    assert snaps[1].rates_hz["rx_0x160"] == pytest.approx(1000.0, rel=3e-3)
    assert snaps[1].counts["rx_0x160"] == 1000  # every frame that came, rejected or not
    # a new trial starts clean
    h.restart()
    later = [s for f in frames(1.2, t0_s=200.0) if (s := h.add(f)) is not None]
    assert later and all(verdict(s).ok for s in later)


def test_a_missed_heartbeat_lowers_its_rate_and_latches_fault():
    snaps = snapshots(frames(3.0, heartbeats_dropped=(25,)))  # at 1.263 s: window 3
    missed = [s.heartbeats_missed for s in snaps]
    assert missed == [0, 0, 1, 1, 1]
    assert snaps[2].heartbeat_gap_ms == pytest.approx(100.0)
    assert snaps[2].fraction("rx_0x030") < health.RATE_LOW_FRACTION
    v = verdict(snaps[2])
    assert not v.ok and v.slow == ["rx HEARTBEAT"]
    assert v.text == "CAN FAULT: 0 rejected, 1 heartbeat missed, off rate: rx HEARTBEAT"
    assert not verdict(snaps[4]).ok and verdict(snaps[4]).slow == []


def test_an_overdue_heartbeat_is_a_fault_before_it_counts_as_missed():
    snaps = snapshots(frames(2.2, heartbeats_until_s=1.3))  # the board's heartbeat stops
    assert snaps[1].heartbeat_age_ms < 75.0 and verdict(snaps[1]).ok
    last = snaps[-1]  # the window ending at 2.0 s: the last heartbeat at 1.263 s
    assert last.heartbeats_missed == 0
    assert last.heartbeat_age_ms == pytest.approx(737.0)
    assert last.rates_hz["rx_0x030"] == 0.0  # seen earlier, silent in this window
    v = verdict(last)
    assert not v.ok
    assert v.text == (
        "CAN FAULT: 0 rejected, 0 heartbeats missed, no heartbeat for 737 ms, "
        "off rate: rx HEARTBEAT"
    )


@pytest.mark.parametrize(
    ("gap_ms", "missed"), [(50, 0), (60, 0), (75, 0), (76, 1), (100, 1), (150, 2), (510, 9)]
)
def test_heartbeats_missing_from_a_gap(gap_ms, missed):
    assert missed_in_gap(gap_ms / 1e3, 0.05) == missed


def test_jitter_is_the_p99_of_the_periods_distance_from_their_median_in_ms():
    t, times = 0.0, []
    for i in range(400):  # 399 periods of 1 ms, but 7 of 1.4 ms: 1.75 % off by 0.4 ms
        times.append(t)
        t += 1.4e-3 if i % 50 == 49 else 1e-3
    assert p99_jitter_ms(times) == pytest.approx(0.4)
    times[-1] += 3e-4  # an eighth, smaller error: still 0.4 at the 99th percentile
    assert p99_jitter_ms(times) == pytest.approx(0.4)
    regular = [i * 1e-3 for i in range(400)]
    regular[200] += 4e-4  # 2 of 399 periods off (one long, one short): below the rank
    assert p99_jitter_ms(regular) == 0.0
    assert p99_jitter_ms([0.0, 1e-3]) == 0.0


def test_the_table_says_zero_rejected_and_every_rate_against_the_dbcs():
    fs = frames(1.2)
    fs.append(CanFrame(100.3, "rx", 0x150, bytes(7)))  # one HEEL_STRIKE: an event frame
    fs.sort(key=lambda f: f.t_host_s)
    md = health.health_markdown(snapshots(fs)[-1])
    lines = md.splitlines()
    assert lines[0] == "**0 rejected**, jitter p99 **0.000 ms**, heartbeat gap **50 ms**"
    assert lines[4:] == [
        "| rx HEARTBEAT | 20.0 (20) | 100 % | 20 |",
        "| rx HEEL_STRIKE | 0.0 (event) | - | 1 |",
        "| rx BOARD_STATE | 1000.0 (1000) | 100 % | 1000 |",
        "| rx LEG_ANGLES | 1000.0 (1000) | 100 % | 1000 |",
        "| tx HOST_CMD | 1000.0 (1000) | 100 % | 1000 |",
    ]
