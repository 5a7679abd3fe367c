"""Reading B of the paper's Table I (presets ``model1_b``, ``model2_b``): the hip mass at
Table IV's 2.2 kg and a 0.2 kg counterweight.

MODEL-NOTES reports, from the project's dynamics (lock law): Model 1 0.6731 m/s, Model 2
0.7417 m/s (10.2 % faster; the paper 10.4 %), restored energy ratio 1.36 (the paper's
Table II: 1.43), max |eig| 0.878 / 0.822, and all eight speed and energy trend signs
of Figs. 5-8 as the paper's. These tests hold the presets to those figures; under Table
I's reading Model 2 is the slower (0.989), which is why reading B exists.
"""

from __future__ import annotations

import pytest

from sim_model.gait import reach_limit_cycle
from sim_model.params import PRESETS, READINGS
from sim_model.sweep import sweep_grid, trend_sign

#: Figs. 5-8: the sign of d(speed)/d(l_6) and d(restored energy)/d(l_6) at each theta_c.
PAPER_SIGNS = {-0.52: ("-", "-"), 0.0: ("-", "-"), 0.79: ("+", "+"), 1.18: ("+", "+")}


@pytest.fixture(scope="module")
def cycles():
    return {name: reach_limit_cycle(PRESETS[name]) for pair in READINGS.values() for name in pair}


def test_reading_b_gaits_match_the_notes(cycles) -> None:
    m1, m2 = cycles["model1_b"], cycles["model2_b"]
    assert m1.gait.speed_m_s == pytest.approx(0.6731, abs=5e-4)
    assert m2.gait.speed_m_s == pytest.approx(0.7417, abs=5e-4)
    assert m1.eigenvalues_abs[0] == pytest.approx(0.878, abs=2e-3)
    assert m2.eigenvalues_abs[0] == pytest.approx(0.822, abs=2e-3)
    assert m1.stable and m2.stable
    ratio = m2.gait.restored_energy_j / m1.gait.restored_energy_j
    assert ratio == pytest.approx(1.36, abs=0.01)


def test_only_reading_b_makes_model2_faster_as_the_paper_says(cycles) -> None:
    """Table II: Model 2 / Model 1 speed 0.6100 / 0.5523 = 1.104."""
    speed = {name: lc.gait.speed_m_s for name, lc in cycles.items()}
    b = speed["model2_b"] / speed["model1_b"]
    table_i = speed["model2"] / speed["model1"]
    assert b == pytest.approx(1.104, abs=0.005)
    assert table_i < 1.0
    # the notes' caveat: Model 2 loses more at heel strike, not "one fourth less"
    loss = {name: lc.gait.impact_loss_j for name, lc in cycles.items()}
    assert loss["model2_b"] > loss["model1_b"]


def test_reading_b_has_every_trend_sign_of_figs_5_to_8() -> None:
    """The Model 2 branch (m_c 0.2 kg) against l_6 = 0 .. 0.15 m, continued from Model 1
    B at each theta_c: the speed and the restored energy move as the paper's figures."""
    angles = tuple(PAPER_SIGNS)
    branches = sweep_grid([0.2], [0.0, 0.05, 0.1, 0.15], angles, base=PRESETS["model1_b"])
    got = {
        th: (trend_sign(br, "speed_m_s"), trend_sign(br, "restored_energy_j"))
        for th, br in zip(angles, branches, strict=True)
    }
    assert all(p.walks for br in branches for p in br)
    assert got == PAPER_SIGNS
