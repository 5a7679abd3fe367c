import math

import pytest

from sim_model.params import MODEL1, MODEL2, PRESETS, WalkerParams, parse_value, resolve_name


def test_presets_hold_table_one():
    p = MODEL2
    assert (p.m_1_kg, p.m_2_kg, p.m_H_kg, p.m_c_kg) == (5.60, 1.55, 0.56, 0.05)
    assert (p.l_2max_m, p.l_3_m, p.l_4_m, p.l_5_m, p.l_6_m) == (0.42, 0.10, 0.30, 0.03, 0.17)
    assert (p.R_m, p.A_m, p.T_set_s, p.theta_c_rad) == (0.50, 0.08, 0.55, 1.18)
    assert MODEL1.m_c_kg == 0.0
    assert set(PRESETS) == {"model1", "model2", "model1_b", "model2_b"}


def test_total_mass_counts_the_hip_once():
    assert MODEL1.total_mass_kg == pytest.approx(14.86)
    assert MODEL2.total_mass_kg == pytest.approx(14.96)


def test_paper_symbols_and_field_names_both_work():
    assert MODEL1.replace(m_c=0.2, l_6=0.1, T_set=0.6).m_c_kg == 0.2
    assert MODEL1.replace(theta_c_rad=0.79).theta_c_rad == 0.79
    assert resolve_name("l_i6") == "l_6_m"
    with pytest.raises(KeyError, match="unknown walker parameter 'x_9'"):
        resolve_name("x_9")


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="not a number"):
        parse_value("A", "big")
    with pytest.raises(ValueError, match="stance_rule"):
        WalkerParams(stance_rule="float")


def test_unlimited_force_packs_as_a_large_finite_number():
    a = MODEL1.to_array()
    assert math.isfinite(a.max())
