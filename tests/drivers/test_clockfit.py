"""Board-to-host clock mapping: drift, latency, stalls, timestamp wrap."""

from __future__ import annotations

import numpy as np

from drivers.board_client import _unwrap_us
from drivers.clockfit import WRAP_US, ClockFit


def test_fit_recovers_drift_and_rides_the_earliest_arrivals() -> None:
    rng = np.random.default_rng(0)
    fit = ClockFit()
    drift = 40e-6
    for k in range(64):
        true_s = 10.0 + 0.05 * k  # host time of the heartbeat's sending
        board_s = 3.2 + true_s * (1 + drift)
        latency = 2e-4 + rng.exponential(3e-4)
        if k in (20, 21, 40):
            latency += 0.06  # a stalled host
        fit.add(board_s, true_s + latency)
    assert 0.0 < fit.drift_ppm < 80.0  # the board's crystal runs fast: 40 ppm
    for true_s in (11.0, 12.5, 13.0):
        board_s = 3.2 + true_s * (1 + drift)
        err = fit.to_host(board_s) - true_s
        assert 0.0 <= err < 4e-4  # the smallest latency seen, never a stall's


def test_reset_forgets_the_old_board() -> None:
    fit = ClockFit()
    fit.add(100.0, 5.0)
    fit.reset()
    fit.add(0.05, 5.1)
    assert abs(fit.to_host(0.05) - 5.1) < 1e-12


def test_microsecond_timestamps_unwrap_near_the_uptime() -> None:
    assert _unwrap_us(1_000_000, 1.0) == 1.0
    wrapped = 5_000_000  # 5 s after the first wrap
    assert abs(_unwrap_us(wrapped, WRAP_US * 1e-6 + 5.0) - (WRAP_US * 1e-6 + 5.0)) < 1e-9
