"""The session plan: counts, orders, determinism, seeds, counterweight changes."""

import dataclasses
from collections import Counter
from pathlib import Path

import pytest

import rig.plan
from rig.plan import PlannedTrial, block_order, plan_trials, trial_seed
from rig.protocol import MAX_TRIALS, load_protocol, parse_protocol

ROOT = Path(__file__).resolve().parents[2]


def sweep(order: str = "randomized-blocks", seed: int = 7, repetitions: int = 4):
    p = load_protocol(ROOT / "protocols/cw_length_sweep.yaml")
    return dataclasses.replace(p, order=order, seed=seed, repetitions=repetitions)


@pytest.mark.parametrize("order", ["sequential", "randomized-blocks"])
def test_plan_has_conditions_times_repetitions_trials(order):
    p = sweep(order)
    plan = plan_trials(p)
    assert len(plan) == p.n_trials == 9 * 4
    assert [t.trial for t in plan] == list(range(1, 37))
    assert Counter(t.condition.index for t in plan) == {i: 4 for i in range(1, 10)}
    for c in p.conditions:  # each condition's repetitions are numbered 1..R in run order
        assert [t.repetition for t in plan if t.condition == c] == [1, 2, 3, 4]


def test_sequential_runs_each_condition_rep_1_to_R_in_turn():
    plan = plan_trials(sweep("sequential", repetitions=3))
    got = [(t.condition.index, t.repetition) for t in plan]
    assert got == [(c, r) for c in range(1, 10) for r in range(1, 4)]


def test_each_randomized_block_has_every_condition_once():
    p = sweep(repetitions=5)
    plan = plan_trials(p)
    n = len(p.conditions)
    orders = []
    for b in range(5):
        block = plan[b * n : (b + 1) * n]
        assert sorted(t.condition.index for t in block) == list(range(1, n + 1))
        assert {t.repetition for t in block} == {b + 1}
        orders.append([t.condition.index for t in block])
    assert len({tuple(o) for o in orders}) > 1, "blocks are shuffled independently"
    assert orders[0] != list(range(1, n + 1))


def test_randomized_blocks_are_deterministic_in_protocol_and_seed():
    a, b = plan_trials(sweep()), plan_trials(sweep())
    assert a == b
    # the same file loaded twice gives the same plan
    path = ROOT / "protocols/cw_length_sweep.yaml"
    assert plan_trials(load_protocol(path)) == plan_trials(load_protocol(path))
    other = plan_trials(sweep(seed=8))
    assert [t.condition.index for t in other] != [t.condition.index for t in a]
    # more repetitions append blocks; they do not reshuffle the earlier ones
    longer = plan_trials(sweep(repetitions=6))
    assert longer[: len(a)] == a


def test_known_block_order_and_seeds():
    """Golden values: a change here changes every recorded session's plan."""
    assert block_order(7, 1, 9) != block_order(7, 2, 9)
    assert trial_seed(0, 1) == 673228719
    assert trial_seed(7, 1) == 3618983171
    assert block_order(7, 1, 9) == [2, 5, 6, 3, 7, 4, 8, 0, 1]


def test_trial_seeds_are_distinct_and_follow_the_trial_number():
    plan = plan_trials(sweep(repetitions=20))
    seeds = [t.seed for t in plan]
    assert len(set(seeds)) == len(seeds)
    assert seeds == [trial_seed(7, t.trial) for t in plan]
    assert all(0 <= s < 2**32 for s in seeds)
    # the order does not change a trial number's seed
    seq = plan_trials(sweep("sequential", repetitions=20))
    assert [t.seed for t in seq] == seeds
    assert trial_seed(7, 3, attempt=2) not in (trial_seed(7, 3), trial_seed(7, 4))
    assert trial_seed(8, 1) != trial_seed(7, 1)


def test_counterweight_changes_sequential():
    plan = plan_trials(sweep("sequential", repetitions=3))
    assert [t.trial for t in plan if t.change_counterweights] == [1, 4, 7, 10, 13, 16, 19, 22, 25]
    assert all(t.new_condition == t.change_counterweights for t in plan)


def test_counterweight_changes_follow_the_previous_trial():
    plan = plan_trials(sweep())
    for prev, t in zip(plan, plan[1:], strict=False):
        assert t.new_condition == (t.condition != prev.condition)
    assert plan[0].new_condition and plan[0].change_counterweights


def test_a_change_without_new_counterweights():
    """Only A changes, or the mass is zero: the operator has nothing to refit."""
    p = parse_protocol(
        """\
name: t
robot: {preset: model2}
conditions:
  list:
    - {A: 0.08}
    - {A: 0.1}
    - {m_c: 0.0, l_6: 0.1}
    - {m_c: 0.0, l_6: 0.17}
repetitions: 1
order: sequential
""",
        "t.yaml",
    )
    plan = plan_trials(p)
    assert [t.new_condition for t in plan] == [True, True, True, True]
    assert [t.change_counterweights for t in plan] == [True, False, True, False]


def test_planned_trial_is_plain_frozen_data():
    t = plan_trials(sweep())[0]
    assert isinstance(t, PlannedTrial)
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.seed = 1
    hash(t)


def test_a_plan_over_the_trial_cap_is_refused_before_it_is_built(monkeypatch):
    """A Protocol changed in Python is not validated again: the plan itself refuses more
    than MAX_TRIALS trials, without drawing a block or a seed."""
    calls = []
    monkeypatch.setattr(rig.plan, "block_order", lambda *a: calls.append(a) or [])
    monkeypatch.setattr(rig.plan, "trial_seed", lambda *a: calls.append(a) or 0)
    p = sweep(repetitions=MAX_TRIALS // 9 + 1)  # 9 conditions
    assert p.n_trials == 9 * (MAX_TRIALS // 9 + 1) > MAX_TRIALS
    with pytest.raises(
        ValueError, match=r"9 conditions x 1112 repetitions = 10008 trials; at most"
    ):
        plan_trials(p)
    assert calls == []


def test_a_plan_within_the_trial_cap_is_built():
    p = dataclasses.replace(sweep("sequential"), repetitions=MAX_TRIALS // 9)
    plan = plan_trials(p)
    assert len(plan) == 9 * (MAX_TRIALS // 9) <= MAX_TRIALS
