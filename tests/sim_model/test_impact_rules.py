"""The two heel-strike laws (``WalkerParams.impact_rule``) and the loss split.

``lock`` is eq. 12 read literally: both telescopic joints stop at the strike, so the
new stance leg's extension (0.18 m/s at 0.877 T_set) is lost in the impact too.
``keep_stance_rate`` lets the new stance leg leave the impact at the rate its eq. 13
trajectory commands, the law of the reconstruction notes' reference gait. The tests
check laws (the constraint rows after the impact, momentum balance, the energy books
with the impulse's work on the moving joint) and the notes' reference figures, which
were computed independently of this code.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_model.control import swing_trajectory
from sim_model.dynamics import impact, impact_jacobian, kinetic_energy, system_dynamics
from sim_model.gait import find_limit_cycle
from sim_model.hybrid import GaitState, SimResult, new_stance_rate, simulate
from sim_model.params import MODEL1, WalkerParams

KEEP = MODEL1.replace(impact_rule="keep_stance_rate")


@pytest.fixture(scope="module")
def lock_cycle():
    return find_limit_cycle(MODEL1)


@pytest.fixture(scope="module")
def keep_walk(lock_cycle) -> SimResult:
    """KEEP walked 30 steps from the lock law's cycle: a transient onto its own."""
    r = simulate(KEEP, lock_cycle.state, 30)
    assert r.failure is None, f"keep_stance_rate fell ({r.failure}) after {r.n_steps} steps"
    return r


def test_impact_rule_is_checked() -> None:
    with pytest.raises(ValueError, match="impact_rule 'bounce' is not one of lock"):
        MODEL1.replace(impact_rule="bounce")


def test_keep_stance_rate_impact_obeys_its_constraints_and_momentum(keep_walk) -> None:
    """After each impact the hip and rolling rows are zero, the old stance leg is locked
    and the new one moves at eq. 13's rate; the impulse is a combination of constraint
    directions; and the energy lost is Carnot's minus the impulse's work on the moving
    joint (b . Lambda), since J_I qd+ = b is not zero here."""
    p = KEEP.to_array()
    for st in keep_walk.steps[:10]:
        q, qm, qp = st.q_minus, st.qd_minus, st.qd_plus
        rate = swing_trajectory(st.period_s, KEEP.l_2max_m, KEEP.A_m, KEEP.T_set_s)[1]
        assert rate > 0.1, "the strike should come while the leg is still extending"
        JI = impact_jacobian(q, p)
        b = np.zeros(6)
        b[5] = rate
        assert np.abs(JI @ qp - b).max() < 1e-10
        M, _ = system_dynamics(q, qm, p)
        impulse = M @ (qp - qm)
        lam, *_ = np.linalg.lstsq(JI.T, impulse, rcond=None)
        assert np.linalg.norm(JI.T @ lam - impulse) / np.linalg.norm(impulse) < 1e-10
        dv = qm - qp
        loss = kinetic_energy(q, qm, p) - kinetic_energy(q, qp, p)
        assert loss == pytest.approx(st.impact_loss_j, rel=1e-12)
        assert loss == pytest.approx(0.5 * dv @ M @ dv - b @ lam, rel=1e-9)


def test_keep_stance_rate_energy_books_close_across_heel_strikes(keep_walk) -> None:
    """The next step starts from its GaitState with the stance rate eq. 13 gives at
    tau0 (the rate the impact left it with), so no energy appears or vanishes there."""
    steps = keep_walk.steps
    for a, b in zip(steps[:-1], steps[1:], strict=True):
        assert (a.energy_end_j - a.impact_loss_j) == pytest.approx(b.energy_start_j, abs=1e-7)
        assert (b.energy_end_j - b.energy_start_j) == pytest.approx(b.work_net_j, abs=1e-7)
    q, qd = steps[-1].start.full_state(KEEP)
    assert qd[3] == pytest.approx(new_stance_rate(KEEP.to_array(), steps[-1].start.tau0_s))
    assert qd[3] > 0.1


def test_both_laws_on_one_pre_impact_state_give_the_notes_losses(lock_cycle) -> None:
    """MODEL-NOTES: applied to the project's (lock) pre-impact state, 0.9615 J locked and
    0.7725 J with the rate kept; the lock's extra is the extension rate's energy."""
    st = lock_cycle.step
    p_lock, p_keep = MODEL1.to_array(), KEEP.to_array()
    ke = kinetic_energy(st.q_minus, st.qd_minus, p_lock)
    locked = ke - kinetic_energy(st.q_minus, impact(st.q_minus, st.qd_minus, p_lock), p_lock)
    rate = new_stance_rate(p_keep, st.period_s)
    kept_v = impact(st.q_minus, st.qd_minus, p_keep, rate)
    kept = ke - kinetic_energy(st.q_minus, kept_v, p_keep)
    assert locked == pytest.approx(0.9615, abs=5e-4)
    assert kept == pytest.approx(0.7725, abs=5e-4)
    assert rate == pytest.approx(0.180, abs=1e-3)
    # the split on the lock's cycle: the parts add up, and the foot's is the rate-kept loss
    assert st.impact_loss_j == pytest.approx(locked, rel=1e-12)
    assert st.impact_loss_foot_j + st.impact_loss_lock_j == pytest.approx(locked, rel=1e-12)
    assert st.impact_loss_foot_j == pytest.approx(kept, abs=1e-4)
    assert st.impact_loss_lock_j == pytest.approx(0.189, abs=2e-3)


@pytest.mark.parametrize(
    ("A_m", "speed", "period", "loss", "max_eig"),
    [(0.08, 0.907, 0.482, 0.764, 0.778), (0.10, 0.944, 0.486, 0.950, 0.766)],
)
def test_keep_stance_rate_reproduces_the_reference_gait(A_m, speed, period, loss, max_eig):
    """MODEL-NOTES' reference gait (an independent reconstruction, the rate-kept law):
    speed, period, heel-strike loss = net actuator work, and the largest |eigenvalue|,
    at the notes' three digits."""
    lc = find_limit_cycle(KEEP.replace(A_m=A_m))
    g = lc.gait
    assert g.speed_m_s == pytest.approx(speed, abs=1.5e-3)
    assert g.step_period_s == pytest.approx(period, abs=1.5e-3)
    assert g.impact_loss_j == pytest.approx(loss, abs=1.5e-3)
    assert g.restored_energy_j == pytest.approx(g.impact_loss_j, abs=1e-6)
    assert lc.eigenvalues_abs[0] == pytest.approx(max_eig, abs=2e-3)
    assert lc.stable
    # under this law the joint costs (almost) nothing at the strike
    assert abs(g.impact_loss_lock_j) < 1e-3 * g.impact_loss_j
    if A_m == 0.08:
        assert g.step_length_m == pytest.approx(0.438, abs=1.5e-3)
        assert g.restored_energy_abs_j == pytest.approx(2.51, abs=0.01)


def test_the_laws_differ_in_the_loss_not_in_the_gait(lock_cycle) -> None:
    """MODEL-NOTES: the lock's extra 0.19 J is put back by the stance PD, so speed,
    period and eigenvalues agree (within 0.3 %; the largest |eigenvalue| 0.31 %)."""
    keep = find_limit_cycle(KEEP, lock_cycle.state, walk_steps=10)
    a, b = lock_cycle.gait, keep.gait
    assert b.speed_m_s == pytest.approx(a.speed_m_s, rel=3e-3)
    assert b.step_period_s == pytest.approx(a.step_period_s, rel=3e-3)
    assert keep.eigenvalues_abs[0] == pytest.approx(lock_cycle.eigenvalues_abs[0], rel=5e-3)
    assert a.impact_loss_j - b.impact_loss_j == pytest.approx(0.19, abs=0.01)


def test_hold_rule_makes_the_laws_the_same() -> None:
    """Under ``hold`` the new stance leg is held still, so there is no rate to keep."""
    p = WalkerParams(stance_rule="hold", impact_rule="keep_stance_rate").to_array()
    assert new_stance_rate(p, 0.45) == 0.0
    assert new_stance_rate(MODEL1.to_array(), 0.45) == 0.0
    s = GaitState(-0.2, 0.415, 0.42, 1.27, 0.48, 0.48)
    assert s.full_state(WalkerParams(stance_rule="hold", impact_rule="keep_stance_rate"))[1][
        3
    ] == pytest.approx(0.0)
