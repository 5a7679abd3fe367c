import dataclasses
import json
import math

import numpy as np
import pytest

import rig.predict as rp
from rig.predict import PredictionRequest, cache_key, predict, predict_many
from rig.stats import wilson_interval
from sim_model.gait import find_limit_cycle
from sim_model.launch import SPREADS, LaunchDistribution
from sim_model.params import MODEL1, MODEL2, WalkerParams, range_of

WIDE = SPREADS["wide"]
N, STEPS = 24, 8


def test_prediction_of_a_walking_condition(tmp_path, counted):
    seen = []
    p = predict(
        MODEL1,
        STEPS,
        WIDE,
        N,
        seed=1,
        workers=1,
        cache_dir=tmp_path,
        progress=lambda d, t: seen.append((d, t)),
    )
    assert counted == [1] and not p.from_cache
    assert seen[-1] == (N, N)
    assert p.n_trials == N and len(p.steps_reached) == N and p.min_steps == STEPS
    assert p.successes == sum(s >= STEPS for s in p.steps_reached)
    assert p.p_success == p.successes / N
    assert (p.ci_low, p.ci_high) == pytest.approx(wilson_interval(p.successes, N))
    assert sum(p.failures.values()) == N - p.successes
    lc = find_limit_cycle(MODEL1)
    g = lc.gait
    assert p.walks and p.no_gait_reason == "" and p.stable == lc.stable
    assert p.speed_m_s == g.speed_m_s and p.stride_m == g.step_length_m
    assert p.period_s == g.step_period_s and p.energy_per_step_j == g.restored_energy_j
    assert p.specific_resistance == g.specific_resistance
    assert p.max_abs_eigenvalue == pytest.approx(lc.eigenvalues_abs[0])


def test_same_seed_same_prediction_other_seed_differs(tmp_path):
    a = predict(MODEL1, STEPS, WIDE, N, seed=5, workers=1, use_cache=False)
    b = predict(MODEL1, STEPS, WIDE, N, seed=5, workers=2, cache_dir=tmp_path)
    c = predict(MODEL1, STEPS, WIDE, N, seed=6, workers=1, use_cache=False)
    assert a == b
    assert a.steps_reached != c.steps_reached
    assert not list(tmp_path.glob("*.tmp"))


def test_second_call_comes_from_the_cache(tmp_path, counted):
    a = predict(MODEL1, STEPS, WIDE, N, seed=2, workers=1, cache_dir=tmp_path)
    seen = []
    b = predict(
        MODEL1,
        STEPS,
        WIDE,
        N,
        seed=2,
        workers=1,
        cache_dir=tmp_path,
        progress=lambda d, t: seen.append((d, t)),
    )
    assert counted == [2]  # one Monte Carlo, not two
    assert b.from_cache and not a.from_cache and a == b
    assert seen == [(N, N)]
    files = list(tmp_path.glob("*.json"))
    assert [f.stem for f in files] == [a.cache_key]
    # a different seed is a different entry
    predict(MODEL1, STEPS, WIDE, N, seed=3, workers=1, cache_dir=tmp_path)
    assert counted == [2, 3] and len(list(tmp_path.glob("*.json"))) == 2


def test_default_cache_dir_from_the_environment(tmp_path, monkeypatch, counted):
    monkeypatch.setenv("WALKER_RIG_CACHE", str(tmp_path / "c"))
    assert rp.default_cache_dir() == tmp_path / "c"
    p = predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1)
    assert (tmp_path / "c" / f"{p.cache_key}.json").exists()
    monkeypatch.delenv("WALKER_RIG_CACHE")
    assert rp.default_cache_dir().parts[-3:] == (".cache", "walker-rig", "predictions")


@pytest.mark.parametrize("garbage", ["{not json", "[]", '{"cache_key": "x"}', ""])
def test_corrupt_cache_file_is_ignored_and_rewritten(tmp_path, counted, garbage):
    key = cache_key(MODEL1, 2, SPREADS["none"], 2, 0)
    path = tmp_path / f"{key}.json"
    path.write_text(garbage)
    p = predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path)
    assert counted == [0] and not p.from_cache
    assert json.loads(path.read_text())["cache_key"] == key
    assert predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path) == p
    assert counted == [0]


def test_a_truncated_entry_with_a_missing_field_is_recomputed(tmp_path, counted):
    p = predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path)
    path = tmp_path / f"{p.cache_key}.json"
    data = json.loads(path.read_text())
    del data["p_success"]
    path.write_text(json.dumps(data))
    q = predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path)
    assert counted == [0, 0] and q == p


def _changed(value, name: str = ""):
    if isinstance(value, str):  # a text parameter: another of its choices
        choices = range_of(name).choices
        return next(c for c in choices if c != value)
    return 1.0 if math.isinf(value) else value * 1.01 + 1e-3


def test_cache_key_changes_with_every_input():
    base = cache_key(MODEL2, 8, WIDE, 100, 0, version="1.0")
    assert base == cache_key(MODEL2, 8, WIDE, 100, 0, version="1.0")
    keys = {base}
    for f in dataclasses.fields(WalkerParams):
        p = dataclasses.replace(MODEL2, **{f.name: _changed(getattr(MODEL2, f.name), f.name)})
        keys.add(cache_key(p, 8, WIDE, 100, 0, version="1.0"))
    for f in dataclasses.fields(LaunchDistribution):
        launch = dataclasses.replace(WIDE, **{f.name: _changed(getattr(WIDE, f.name))})
        keys.add(cache_key(MODEL2, 8, launch, 100, 0, version="1.0"))
    keys.add(cache_key(MODEL2, 9, WIDE, 100, 0, version="1.0"))
    keys.add(cache_key(MODEL2, 8, WIDE, 101, 0, version="1.0"))
    keys.add(cache_key(MODEL2, 8, WIDE, 100, 1, version="1.0"))
    keys.add(cache_key(MODEL2, 8, WIDE, 100, 0, version="1.1"))
    n_inputs = len(dataclasses.fields(WalkerParams)) + len(dataclasses.fields(LaunchDistribution))
    assert len(keys) == 1 + n_inputs + 4
    # the installed version is the default, and 0 and 0.0 are the same condition
    assert cache_key(MODEL2, 8, WIDE, 100, 0) == cache_key(
        MODEL2, 8, WIDE, 100, 0, version=rp.software_version()
    )
    assert cache_key(MODEL1.replace(m_c=0), 8, WIDE, 100, 0) == cache_key(
        MODEL1.replace(m_c=0.0), 8, WIDE, 100, 0
    )


def test_software_version_change_invalidates_the_cache(tmp_path, monkeypatch, counted):
    predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path)
    monkeypatch.setattr(rp, "software_version", lambda: "99.0")
    predict(MODEL1, 2, SPREADS["none"], 2, seed=0, workers=1, cache_dir=tmp_path)
    assert counted == [0, 0] and len(list(tmp_path.glob("*.json"))) == 2


def test_condition_without_a_gait_still_gets_a_monte_carlo(tmp_path):
    heavy = MODEL2.replace(m_c=0.5, l_6=0.15)
    p = predict(heavy, STEPS, WIDE, 10, seed=0, workers=1, cache_dir=tmp_path)
    assert not p.walks and p.no_gait_reason and not p.stable
    assert math.isnan(p.speed_m_s) and math.isnan(p.max_abs_eigenvalue)
    assert p.n_trials == 10 and 0.0 <= p.p_success <= 1.0
    q = predict(heavy, STEPS, WIDE, 10, seed=0, workers=1, cache_dir=tmp_path)
    assert q.from_cache and q.no_gait_reason == p.no_gait_reason
    assert math.isnan(q.speed_m_s) and q.steps_reached == p.steps_reached


def test_predict_many_in_order_with_the_cache(tmp_path, counted):
    items = [
        PredictionRequest(MODEL1, 4, WIDE, "model 1"),
        (MODEL1, 4, SPREADS["small"]),
    ]
    out = predict_many(items, 10, seed=0, workers=1, cache_dir=tmp_path)
    assert len(counted) == 2 and len(out) == 2
    again = predict_many(items, 10, seed=0, workers=1, cache_dir=tmp_path, show_progress=False)
    assert len(counted) == 2 and all(p.from_cache for p in again)
    assert again == out
    alone = predict(MODEL1, 4, SPREADS["small"], 10, seed=0, workers=1, use_cache=False)
    assert alone == out[1]
    assert np.all(np.array(out[1].steps_reached) <= 4)


def test_a_disturbed_prediction_has_its_own_key_and_falls_later(tmp_path):
    """``model: {disturbance: ...}``: the model walks with per-step disturbances, so its
    falls spread past the launch; the cache keeps it apart from the undisturbed one
    (whose key stays what it was)."""
    from rig.protocol import parse_protocol
    from sim_model.launch import StepDisturbance

    kick = StepDisturbance(0.15, 0.3)
    assert cache_key(MODEL2, 8, WIDE, 100, 0, version="1") != cache_key(
        MODEL2, 8, WIDE, 100, 0, version="1", disturbance=kick
    )
    assert cache_key(MODEL2, 8, WIDE, 100, 0, version="1") == cache_key(
        MODEL2, 8, WIDE, 100, 0, version="1", disturbance=StepDisturbance()
    )
    small = SPREADS["small"]
    quiet, rough = predict_many(
        [PredictionRequest(MODEL2, 12, small), PredictionRequest(MODEL2, 12, small, "", kick)],
        n_trials=200, seed=2, workers=1, cache_dir=tmp_path, show_progress=False,
    )  # fmt: skip
    assert rough.p_success < quiet.p_success
    late = lambda p: sum(2 <= k < 12 for k in p.steps_reached)  # noqa: E731
    assert late(rough) > late(quiet)
    text = """
name: d
robot: {preset: model2}
conditions: {list: [{m_c: 0.05}]}
repetitions: 1
model: {trials: 10, disturbance: {sigma_dtheta_1_rad_s: 0.15, sigma_dtheta_2_rad_s: 0.3}}
"""
    p = parse_protocol(text)
    assert p.model_disturbance == kick
    assert p.resolved()["model"]["disturbance"] == {"sigma_dtheta_1_rad_s": 0.15,
                                                    "sigma_dtheta_2_rad_s": 0.3}  # fmt: skip
    from rig.protocol import protocol_from_resolved

    assert protocol_from_resolved(p.resolved()) == p
