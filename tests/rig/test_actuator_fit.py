"""The actuator's lag and force limit are identified from what a session's logs hold.

Exact data (the board's lag applied to a known command) give the lag back to rounding
error; short sessions on virtual robots with an 80 Hz and a 40 Hz actuator each give an
interval that holds the truth and not the other value, and so does one with a lab's
hidden truth (wide, biased launches and heel-strike kicks), where trials fall, some
before their first strike; an actuator without lag is reported as a lower bound, not a
finite interval. The fit takes the trial logs only
(never virtual_truth.yaml nor the protocol's ``virtual:`` settings).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rig.actuator_fit import (
    LENGTH_STEP_M,
    SHARE_SYSTEMATIC,
    Rebuilt,
    _rows,
    alpha_of_bandwidth,
    bandwidth_of_alpha,
    fit_actuator,
    fit_rebuilt,
    lag,
    rebuild_commands,
    trial_moments,
)
from rig.session import load_session
from tests.rig.report_fixtures import record_virtual_session

DT = 0.001


def _exact_trial(rng: np.random.Generator, alpha: float, limit_n: float = math.inf) -> Rebuilt:
    """A command with steps and ramps (what heel strikes and swings do), delivered
    through the board's lag exactly: no noise, no rounding."""
    n = 3000
    t = np.arange(n) * DT
    c = np.zeros((n, 2))
    for leg in range(2):
        steps = np.cumsum(rng.normal(0.0, 40.0, n) * (rng.random(n) < 0.004))
        c[:, leg] = 60.0 * np.sin(2 * np.pi * (2.0 + leg) * t + rng.random()) + steps
    u = lag(c[:-1], np.zeros(2), alpha, limit_n)
    z = np.zeros((n, 2))
    zz = np.zeros((n, 2, 2))
    return Rebuilt(t, u, c, z, z, z, zz, zz, zz, z, np.array([], int), np.ones(n, bool), DT)


@pytest.mark.parametrize("bandwidth_hz", [40.0, 80.0, 250.0])
def test_exact_data_give_the_lag_back(bandwidth_hz: float) -> None:
    rng = np.random.default_rng(1)
    alpha = alpha_of_bandwidth(bandwidth_hz, DT)
    fit = fit_rebuilt([_exact_trial(rng, alpha) for _ in range(3)], noise=False)
    assert fit.bandwidth_hz == pytest.approx(bandwidth_hz, rel=1e-6)
    assert fit.alpha == pytest.approx(alpha, rel=1e-6)
    assert fit.pinned and fit.ci_low_hz <= bandwidth_hz <= fit.ci_high_hz
    assert not fit.force_limit.reached
    assert bandwidth_of_alpha(alpha_of_bandwidth(80.0, DT), DT) == pytest.approx(80.0)


def test_exact_data_at_a_force_limit_give_the_limit_and_the_lag() -> None:
    rng = np.random.default_rng(2)
    alpha = alpha_of_bandwidth(60.0, DT)
    fit = fit_rebuilt([_exact_trial(rng, alpha, 70.0) for _ in range(3)], noise=False)
    assert fit.force_limit.reached and fit.force_limit.estimate_n == pytest.approx(70.0)
    assert fit.force_limit.ci_low_n <= 70.0 <= fit.force_limit.ci_high_n
    assert fit.bandwidth_hz == pytest.approx(60.0, rel=1e-6)


def test_no_lag_is_alpha_one() -> None:
    rng = np.random.default_rng(3)
    fit = fit_rebuilt([_exact_trial(rng, 1.0) for _ in range(3)], noise=False)
    assert fit.alpha == pytest.approx(1.0, abs=1e-9)
    assert math.isinf(fit.bandwidth_hz) and not fit.pinned and math.isinf(fit.ci_high_hz)


PROTOCOL = """
name: actuator
robot: {{preset: model2}}
controller: {{A: 0.08, T_set: 0.55, rate_hz: 1000}}
success: {{min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 8}}
conditions:
  grid: {{l_6: [0.17]}}
repetitions: 4
order: sequential
seed: 11
launch: {{spread: small}}
model: {{trials: 20}}
virtual:
  actuator_bandwidth_hz: {bw}
"""


def _record(tmp_path_factory, bw: str) -> Path:
    return Path(record_virtual_session(PROTOCOL.format(bw=bw),
                                       tmp_path_factory.mktemp("act") / "s"))  # fmt: skip


def _fit_session(tmp_path_factory, bw: str, dir: Path | None = None):
    s = load_session(dir or _record(tmp_path_factory, bw))
    return fit_actuator([s.read(r) for r in s.trials])


@pytest.fixture(scope="module")
def fit80(tmp_path_factory):
    return _fit_session(tmp_path_factory, "80")


@pytest.fixture(scope="module")
def session40(tmp_path_factory) -> Path:
    return _record(tmp_path_factory, "40")


@pytest.fixture(scope="module")
def fit40(tmp_path_factory, session40):
    return _fit_session(tmp_path_factory, "40", session40)


@pytest.fixture(scope="module")
def fit_ideal(tmp_path_factory):
    return _fit_session(tmp_path_factory, ".inf")


def test_the_default_80_hz_actuator_is_recovered(fit80) -> None:
    assert fit80.pinned and fit80.n_trials == 4, fit80
    assert fit80.ci_low_hz <= 80.0 <= fit80.ci_high_hz, fit80
    assert not fit80.ci_low_hz <= 40.0 <= fit80.ci_high_hz, fit80
    # 450 N is far above what this gait asks: a lower bound only
    limit = fit80.force_limit
    assert not limit.reached and limit.estimate_n < 450.0 and math.isinf(limit.ci_high_n)


def test_a_40_hz_actuator_is_told_apart(fit40) -> None:
    assert fit40.pinned, fit40
    assert fit40.ci_low_hz <= 40.0 <= fit40.ci_high_hz, fit40
    assert not fit40.ci_low_hz <= 80.0 <= fit40.ci_high_hz, fit40


def test_an_ideal_actuator_is_a_lower_bound_not_an_interval(fit_ideal) -> None:
    assert not fit_ideal.pinned, fit_ideal
    assert math.isinf(fit_ideal.ci_high_hz), fit_ideal
    assert fit_ideal.ci_low_hz > 80.0, fit_ideal
    assert fit_ideal.describe().startswith("above ")


def test_rig_calibrate_fit_actuator_reports_it_without_the_virtual_settings(
    session40, fit40, tmp_path
) -> None:
    """``rig calibrate --fit actuator`` gives the fit's bandwidth and interval, and the
    same with the protocol's ``virtual:`` section (where the 40 Hz is) and
    virtual_truth.yaml removed from the session: it reads neither."""
    import shutil

    import yaml

    from rig.calibrate import calibrate

    cal, _, _ = calibrate([session40], ("actuator",))
    e = cal.parameters["actuator_bandwidth_hz"]
    assert (e.estimate, e.ci_low, e.ci_high, e.pinned) == pytest.approx(
        (fit40.bandwidth_hz, fit40.ci_low_hz, fit40.ci_high_hz, True)
    )
    assert math.isinf(e.nominal) and not cal.parameters["force_limit_n"].pinned
    bare = tmp_path / "bare"
    shutil.copytree(session40, bare)
    (bare / "virtual_truth.yaml").unlink(missing_ok=True)
    meta = yaml.safe_load((bare / "session.yaml").read_text())
    assert meta["protocol"].pop("virtual", None) is not None
    (bare / "session.yaml").write_text(yaml.safe_dump(meta))
    again, _, _ = calibrate([bare], ("actuator",))
    assert again.parameters["actuator_bandwidth_hz"] == e


LAB_PROTOCOL = """
name: actuator-lab
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 8}
conditions:
  list:
    - {m_c: 0.0}
    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}
repetitions: 3
order: sequential
seed: 1
launch: {spread: nominal}
model: {trials: 20}
virtual:
  truth:
    launch: {sigma_theta_1_rad: 0.05, sigma_dtheta_1_rad_s: 0.4, sigma_dtheta_2_rad_s: 0.8,
             mean_theta_1_rad: 0.015, mean_dtheta_1_rad_s: 0.15, mean_dtheta_2_rad_s: -0.25}
    disturbance: {sigma_dtheta_1_rad_s: 0.06, sigma_dtheta_2_rad_s: 0.12}
"""


def test_falls_and_kicks_of_a_lab_session_keep_the_80_hz(tmp_path) -> None:
    """protocols/virtual_paper_lab.yaml's truth, short: trials that fall (two of them
    before any strike) and kicks at each strike. A robot down before its first strike
    delivers no force while the host still sends TRACK until it sees the fall (up to
    the 1.5 s step timeout); those samples, left in, gave 0.8 Hz (0.1-80.1) here and
    1.4 Hz on the lab's 60 trials."""
    s = load_session(record_virtual_session(LAB_PROTOCOL, tmp_path / "s"))
    logs = [s.read(r) for r in s.trials]
    assert any(g.result.outcome == "fall" and not g.heel_strikes for g in logs)
    assert any(g.result.outcome == "fall" and g.heel_strikes for g in logs)
    fit = fit_actuator(logs)
    assert fit.pinned and fit.ci_low_hz <= 80.0 <= fit.ci_high_hz, fit
    assert not fit.ci_low_hz <= 40.0 <= fit.ci_high_hz, fit
    assert fit.bandwidth_hz == pytest.approx(80.0, rel=0.1), fit


def _board_commands(monkeypatch) -> list[tuple[np.ndarray, np.ndarray]]:
    """Record what the virtual board commanded each period, with the lengths it
    measured: (measured rows (2 x 4), commanded force (2,)) per call."""
    import drivers.virtual.board as board

    seen: list[tuple[np.ndarray, np.ndarray]] = []
    actuate = board.board_actuation

    def recording(y, stance, meas, l_d, v_d, a_d, p, u, alpha, limit, passive):
        u0 = u.copy()
        actuate(y, stance, meas, l_d, v_d, a_d, p, u, alpha, limit, passive)
        seen.append((meas.copy(), u0 + (u - u0) / alpha))

    monkeypatch.setattr(board, "board_actuation", recording)
    return seen


def _aligned(rb: Rebuilt, meas_l: np.ndarray) -> int:
    """The board call index of the trial's first usable sample: where 200 measured
    lengths, rounded as BOARD_STATE rounds them, equal the trial's (noise makes the
    match unique)."""
    i0 = int(np.flatnonzero(rb.usable)[0])
    rounded = np.round(meas_l / LENGTH_STEP_M) * LENGTH_STEP_M
    for j in np.flatnonzero(np.all(np.abs(rounded - rb.l_m[i0]) < 1e-9, axis=1)):
        if np.allclose(rounded[j : j + 200], rb.l_m[i0 : i0 + 200], atol=1e-9):
            return int(j) - i0
    raise AssertionError("the board's lengths do not match the trial's")


def test_the_simulated_noise_share_is_the_one_the_boards_own_commands_show(
    tmp_path, monkeypatch
) -> None:
    """The compensation's premise, checked against what the host never sees: the board's
    own commands. The host's error h = c_hat - c and the board's gap x' = c - u give
    the realized share sum(h^2 + h x') of the lag equation's sums; the host's simulation
    of it (the closed loop on the sensors' noise, the board's rate noise from the
    residual) must be within SHARE_SYSTEMATIC of it, and with the realized share the
    estimate is the board's lag to 1 %."""
    seen = _board_commands(monkeypatch)
    s = load_session(record_virtual_session(PROTOCOL.format(bw="80"), tmp_path / "s"))
    meas = np.array([m for m, _ in seen])
    board_c = np.array([c for _, c in seen])
    logs = [s.read(r) for r in s.trials]
    rbs = [rebuild_commands(g, g.params, 3) for g in logs]
    limit = max(float(np.abs(rb.u_n).max()) for rb in rbs)
    a_true = alpha_of_bandwidth(80.0, DT)
    fit = fit_rebuilt(rbs, n_boot=50, delay=3)
    realized = simulated = sxy = sxx = cxy = 0.0
    for i, rb in enumerate(rbs):
        off = _aligned(rb, meas[:, :, 0])
        k = _rows(rb, limit)
        c = board_c[k + off]
        h = rb.c_n[k] - c
        realized += float(np.sum(h * h + h * (c - rb.u_n[k])))
        m = trial_moments(rb, a_true, limit, i, True, fit.rate_noise_m_s)
        simulated += m.cxx - m.cxy
        sxy, sxx, cxy = sxy + m.sxy, sxx + m.sxx, cxy + m.cxy
    ratio = realized / simulated
    assert 1.0 / (1.0 + SHARE_SYSTEMATIC) < ratio < 1.0 + SHARE_SYSTEMATIC, ratio
    assert (sxy - cxy) / (sxx - cxy - realized) == pytest.approx(a_true, rel=0.01)
    assert fit.rate_noise_m_s == pytest.approx(25 * 2e-4, rel=0.2), fit


def test_a_noise_free_length_sensor_is_said_to_be_unfit_for_the_lag(tmp_path) -> None:
    """Lengths that scatter less than their own rounding (a noise-free encoder) round to
    a staircase whose rate errors cannot be simulated: 80 Hz read 25-28 Hz with an
    interval excluding 80. The fit says so instead of pinning a wrong value."""
    text = PROTOCOL.format(bw="80").replace("repetitions: 4", "repetitions: 2")
    text += "  length_noise_m: 0.0\n"
    s = load_session(record_virtual_session(text, tmp_path / "s"))
    fit = fit_actuator([s.read(r) for r in s.trials], n_boot=50)
    assert not fit.pinned and "rounding" in fit.reason, fit
    assert fit.describe().startswith("not pinned: the leg lengths scatter by"), fit
