import numpy as np

from sim_model.gait import find_limit_cycle
from sim_model.montecarlo import SPREADS, LaunchDistribution, survival, trial_rng
from sim_model.params import MODEL1


def test_same_seed_same_trials_whatever_the_worker_count():
    centre = find_limit_cycle(MODEL1).state
    wide = SPREADS["wide"]
    a = survival(MODEL1, 4, 30, wide, seed=3, workers=1, centre=centre)
    b = survival(MODEL1, 4, 30, wide, seed=3, workers=2, centre=centre)
    c = survival(MODEL1, 4, 30, wide, seed=4, workers=1, centre=centre)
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
