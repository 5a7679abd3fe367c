"""The predictive check of step counts: calibrated where the model is right, and able to
see what the success rate cannot (falls at other steps)."""

from __future__ import annotations

import numpy as np
import pytest

from rig.stats import predictive_check

#: A model whose falls are at the launch (steps 0-1) and 75 % of launches walk 8 steps.
MODEL_P = np.array([0.15, 0.08, 0.01, 0.005, 0.005, 0.0, 0.0, 0.0, 0.75])


def _model_steps(rng, n=2000) -> np.ndarray:
    return rng.choice(9, size=n, p=MODEL_P / MODEL_P.sum())


def test_sessions_drawn_from_the_model_are_rejected_at_about_the_nominal_rate() -> None:
    rng = np.random.default_rng(1)
    model = _model_steps(rng)
    p = [
        predictive_check(rng.choice(9, 20, p=MODEL_P / MODEL_P.sum()), model, 8, 1000, i).p_value
        for i in range(200)
    ]
    # a valid p-value: about 5 % of model-drawn sessions below 0.05 (binomial 200 x 0.05:
    # 10 +- 3), and not piled up at 1 either
    assert 3 <= sum(x < 0.05 for x in p) <= 18, sorted(p)[:20]
    assert 0.35 <= float(np.median(p)) <= 0.75


def test_falls_at_other_steps_are_seen_where_the_success_rate_agrees() -> None:
    """15 of 20 succeed, as the model says, but the five falls come at step 5, where the
    model never falls: the check rejects; a session falling at the launch does not."""
    model = _model_steps(np.random.default_rng(2))
    late = [8] * 15 + [5] * 5
    early = [8] * 15 + [0, 0, 0, 1, 1]
    c_late = predictive_check(late, model, 8)
    c_early = predictive_check(early, model, 8)
    assert c_late.p_value < 0.01 < 0.2 < c_early.p_value
    assert c_late.observed == (0, 0, 0, 0, 0, 5, 0, 0, 15)
    assert c_late.observed_mean_steps == pytest.approx((15 * 8 + 5 * 5) / 20)
    assert c_late.model_mean_steps == pytest.approx(np.mean(model))


def test_counts_above_the_cap_are_capped_and_bad_arguments_refused() -> None:
    c = predictive_check([9, 12, 8], [8, 8, 3], 8, 100)
    assert c.observed[-1] == 3 and c.n == 3
    with pytest.raises(ValueError, match="cap 0"):
        predictive_check([1], [1], 0)
