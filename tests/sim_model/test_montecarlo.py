import numpy as np
import pytest

from sim_model.dynamics import N_Q, N_Y, rhs, rhs_mech, workspace
from sim_model.events import EV_FOOT_DOWN
from sim_model.gait import find_limit_cycle
from sim_model.hybrid import _full_state_into, simulate, walk_outcome, walk_outcomes
from sim_model.integrators import fast
from sim_model.montecarlo import (
    SPREADS,
    LaunchDistribution,
    launch_centre,
    survival,
    trial_rng,
)
from sim_model.params import MODEL1, MODEL2

PRESETS = {"model1": MODEL1, "model2": MODEL2}


def test_same_seed_same_trials_whatever_the_worker_count():
    centre = find_limit_cycle(MODEL1).state
    wide = SPREADS["wide"]
    for exact in (False, True):
        a = survival(MODEL1, 4, 30, wide, seed=3, workers=1, centre=centre, exact=exact)
        b = survival(MODEL1, 4, 30, wide, seed=3, workers=2, centre=centre, exact=exact)
        c = survival(MODEL1, 4, 30, wide, seed=4, workers=1, centre=centre, exact=exact)
        assert np.array_equal(a.steps_reached, b.steps_reached)
        assert a.failures == b.failures
        assert not np.array_equal(a.steps_reached, c.steps_reached)


def test_launch_on_the_limit_cycle_always_walks_and_a_wild_one_rarely():
    centre = find_limit_cycle(MODEL1).state
    calm = survival(MODEL1, 6, 10, SPREADS["none"], seed=0, workers=1, centre=centre)
    assert calm.successes == 10 and calm.p_success == 1.0
    wild = LaunchDistribution(0.2, 2.0, 4.0)
    r = survival(MODEL1, 6, 40, wild, seed=0, workers=1, centre=centre)
    assert r.successes < 20
    assert sum(r.failures.values()) == 40 - r.successes
    lo, hi = r.interval()
    assert lo <= r.p_success <= hi


def test_each_trial_has_its_own_stream():
    x = trial_rng(7, 0).standard_normal(3)
    assert np.array_equal(x, trial_rng(7, 0).standard_normal(3))
    assert not np.array_equal(x, trial_rng(7, 1).standard_normal(3))


# --- the outcome path (the default) against the rtol 1e-9 path ----------------------


def _launches(params, n: int, seed: int = 0):
    centre = launch_centre(params)
    return [SPREADS["nominal"].sample(centre, trial_rng(seed, i)) for i in range(n)]


def _agreement(name: str, n: int, workers: int | None):
    """Steps reached by the same n nominal launches (survival's seeds) on both paths."""
    params = PRESETS[name]
    kw = dict(launch=SPREADS["nominal"], seed=0, centre=launch_centre(params))
    fast_path = survival(params, 8, n, workers=1, **kw)
    exact = survival(params, 8, n, workers=workers, exact=True, **kw)
    differ = np.flatnonzero(fast_path.steps_reached != exact.steps_reached)
    listed = [
        (int(i), int(exact.steps_reached[i]), int(fast_path.steps_reached[i])) for i in differ
    ]
    return 1.0 - differ.size / n, listed, exact


@pytest.mark.parametrize("name", PRESETS)
def test_outcome_path_reaches_the_same_steps_as_the_exact_path(name):
    # measured: 2000 of 2000 per preset agree (the slow test asks 99.5 %); on 200, allow 2
    agree, listed, exact = _agreement(name, 200, workers=1)
    assert agree >= 0.99, f"{name}: (index, exact steps, fast steps) {listed}"
    # the sample holds falls as well as walks, so the agreement means something
    assert 0 < exact.successes < 200


@pytest.mark.slow
@pytest.mark.parametrize("name", PRESETS)
def test_outcome_path_agrees_on_2000_launches(name):
    agree, listed, _ = _agreement(name, 2000, workers=2)
    assert agree >= 0.995, f"{name}: (index, exact steps, fast steps) {listed}"


def test_outcome_path_is_deterministic_and_chunk_independent():
    launches = _launches(MODEL2, 60)
    whole = walk_outcomes(MODEL2, launches, 8)
    again = walk_outcomes(MODEL2, launches, 8)
    assert np.array_equal(whole.steps, again.steps) and whole.failures == again.failures
    assert np.array_equal(whole.t_end_s, again.t_end_s)
    # each trial alone, or in another batch, walks exactly as in the whole batch
    for i in (0, 7, 31, 59):
        n, failure = walk_outcome(MODEL2, launches[i], 8)
        assert (n, failure or "") == (whole.steps[i], whole.failures[i])
    part = walk_outcomes(MODEL2, launches[40:], 8)
    assert np.array_equal(part.t_end_s, whole.t_end_s[40:])
    # and in survival, whatever the number of workers
    centre = launch_centre(MODEL2)
    kw = dict(launch=SPREADS["nominal"], seed=0, centre=centre)
    one = survival(MODEL2, 8, 60, workers=1, **kw)
    two = survival(MODEL2, 8, 60, workers=2, **kw)
    assert np.array_equal(one.steps_reached, whole.steps)
    assert np.array_equal(one.steps_reached, two.steps_reached) and one.failures == two.failures


def test_outcome_path_reports_simulates_failures():
    """Same reasons as simulate for the launches that fall (on a wide spread, many do)."""
    centre = launch_centre(MODEL1)
    launches = [SPREADS["wide"].sample(centre, trial_rng(5, i)) for i in range(40)]
    r = walk_outcomes(MODEL1, launches, 6)
    ref = [simulate(MODEL1, s, 6) for s in launches]
    same = [
        (int(n), f) == (x.n_steps, x.failure or "")
        for n, f, x in zip(r.steps, r.failures, ref, strict=True)
    ]
    assert sum(same) >= 39
    assert len({x.failure for x in ref if x.failure}) >= 2  # more than one way to fall


def test_outcome_path_at_the_exact_tolerance_walks_simulates_steps():
    """The same hybrid logic: at rtol 1e-9 the heel strikes come at simulate's times."""
    for start in _launches(MODEL2, 5):
        ref = simulate(MODEL2, start, 8)
        r = walk_outcomes(MODEL2, [start], 8, rtol=1e-9, atol=1e-11)
        assert (r.steps[0], r.failures[0]) == (ref.n_steps, ref.failure or "")
        t_ref = ref.failure_time_s if ref.failure else ref.heel_strike_times_s[-1]
        assert r.t_end_s[0] == pytest.approx(t_ref, abs=1e-8)


def test_the_outcome_paths_pieces_are_the_exact_paths_arithmetic():
    """rhs_mech is rhs without the work integrals, bit for bit; so is the state."""
    start = _launches(MODEL2, 3)[2]
    q, qd = start.full_state(MODEL2)
    y16 = np.empty(2 * N_Q)
    p = MODEL2.to_array(tau0_s=start.tau0_s, l_hold_m=start.l_1_m)
    _full_state_into(start.to_vector(), p, y16)
    assert np.array_equal(y16, np.concatenate([q, qd]))
    y18 = np.zeros(N_Y)
    y18[: 2 * N_Q] = y16
    d18, d16 = np.empty(N_Y), np.empty(2 * N_Q)
    ws = workspace()
    for t in (0.0, 0.01, 0.3):
        u18 = rhs(t, y18, p, d18)
        u16 = rhs_mech(t, y16, p, d16, ws)
        assert np.array_equal(d16, d18[: 2 * N_Q]) and np.array_equal(u16, u18)


def test_a_foot_grazing_the_ground_inside_one_step_is_found():
    """MODEL1 launch 596 walks one step; at the next lift-off the foot sinks back 17 um
    for 18 ms. At rtol 1e-9 the steps are short enough to end inside the dip; at the
    outcome path's tolerance one step spans it, and only the search inside steps
    finds the scuff."""
    start = _launches(MODEL1, 597)[596]
    ref = simulate(MODEL1, start, 2)
    assert (ref.n_steps, ref.failure) == (1, "scuff")
    after = simulate(MODEL1, start, 1).final
    p = MODEL1.to_array(tau0_s=after.tau0_s, l_hold_m=after.l_1_m)
    y0 = np.empty(2 * N_Q)
    _full_state_into(after.to_vector(), p, y0)
    stops = np.array([MODEL1.T_set_s])
    t_ref = ref.failure_time_s - ref.heel_strike_times_s[0]
    status, t, *_ = fast.integrate_motion(0.0, y0, p, 1.5, 1e-5, 1e-6, stops, workspace())
    assert status == EV_FOOT_DOWN and t == pytest.approx(t_ref, abs=2e-4)
    # the plain sign test at the same tolerance misses it: the foot lands 0.45 s later
    y18 = np.zeros(N_Y)
    y18[: 2 * N_Q] = y0
    status, t_plain, *_ = fast.integrate_step(0.0, y18, p, 1.5, 1e-5, 1e-6)
    assert status == EV_FOOT_DOWN and t_plain > 0.1
    assert walk_outcome(MODEL1, start, 8) == (1, "scuff")
