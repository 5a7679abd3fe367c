"""How numbers are written: full precision in the CSV files, one fixed format per column in
the HTML and Markdown pages.

CSV: floats as Python ``repr`` (they read back exactly), ``nan`` for a missing value,
booleans as ``True``/``False`` and an empty cell for "no test". Pages: the column's kind below
(rates and probabilities to 3 decimals, p-values to 3 decimals or ``<0.001``, steps to 0.1
below 100 and 3 significant digits above...), "–" for a
missing value (None, nan, an empty cell) of any kind, "∞" for an infinite one.
``display_csv`` turns a CSV cell into the page's text, so a test can check that the page
shows exactly what the CSV holds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

DASH = "–"

#: kind -> how a finite float is written.
_FLOAT_FORMATS = {
    "rate": "{:.3f}",
    "m": "{:.3f}",
    "kg": "{:.3f}",
    "rad": "{:.2f}",
    "steps": "{:.1f}",
    "s": "{:.3f}",
    "m_s": "{:.3f}",
    "j": "{:.3f}",
    "sr": "{:.4f}",
    "eig": "{:.3f}",
    "coef": "{:.3g}",
    "hazard": "{:.4f}",
    "claim": "{:.4g}",
}

#: column name -> kind ("int", "bool", "text", "p" or a key of _FLOAT_FORMATS).
KINDS: dict[str, str] = {
    "condition": "int",
    "m_c_kg": "kg",
    "l_6_m": "m",
    "theta_c_rad": "rad",
    "trials": "int",
    "successes": "int",
    "success_rate": "rate",
    "ci_low": "rate",
    "ci_high": "rate",
    "model_p": "rate",
    "model_ci_low": "rate",
    "model_ci_high": "rate",
    "calibrated_p": "rate",
    "calibrated_ci_low": "rate",
    "calibrated_ci_high": "rate",
    "held_out": "text",
    "steps_observed": "text",
    "observed_mean_steps": "steps",
    "nominal_mean_steps": "steps",
    "nominal_check_p": "p",
    "calibrated_mean_steps": "steps",
    "calibrated_check_p": "p",
    "p_value": "p",
    "agree": "bool",
    "verdict": "text",
    "difference": "rate",
    "diff_ci_low": "rate",
    "diff_ci_high": "rate",
    "equivalence_margin": "rate",
    "tost_p": "p",
    "tost_p_holm": "p",
    "power": "rate",
    # comparisons.csv
    "a": "int",
    "b": "int",
    "label_a": "text",
    "label_b": "text",
    "source": "text",
    "trials_a": "int",
    "successes_a": "int",
    "rate_a": "rate",
    "trials_b": "int",
    "successes_b": "int",
    "rate_b": "rate",
    "odds_ratio": "coef",
    "or_ci_low": "coef",
    "or_ci_high": "coef",
    "alternative": "text",
    "mean_steps": "steps",
    "mean_speed_m_s": "m_s",
    "mean_stride_m": "m",
    "label": "text",
    "aborted": "int",
    "falls": "int",
    "ci_method": "text",
    "median_steps": "steps",
    "steps_std": "steps",
    "max_steps_reached": "int",
    "speed_std_m_s": "m_s",
    "stride_std_m": "m",
    "mean_period_s": "s",
    "period_std_s": "s",
    "n_periods": "int",
    "energy_per_step_j": "j",
    "specific_resistance": "sr",
    "hazard": "rate",
    "hazard_ci_low": "rate",
    "hazard_ci_high": "rate",
    "mfpt_steps": "steps",
    "mfpt_ci_low": "steps",
    "mfpt_ci_high": "steps",
    "launch_trials": "int",
    "launch_falls": "int",
    "launch_fail_p": "rate",
    "launch_fail_ci_low": "rate",
    "launch_fail_ci_high": "rate",
    "walking_falls": "int",
    "walking_steps_at_risk": "int",
    "step_hazard": "hazard",
    "step_hazard_ci_low": "hazard",
    "step_hazard_ci_high": "hazard",
    "walking_mfpt_steps": "steps",
    "walking_mfpt_ci_low": "steps",
    "walking_mfpt_ci_high": "steps",
    "model_launch_fail_p": "rate",
    "model_step_hazard": "hazard",
    "model_walking_mfpt_steps": "steps",
    # the trend table (page only)
    "lr_p": "p",
    "wald_p": "p",
    "test": "text",
    "p_holm": "p",
    "model_trials": "int",
    "model_successes": "int",
    "model_walks": "bool",
    "model_stable": "bool",
    "model_speed_m_s": "m_s",
    "model_stride_m": "m",
    "model_period_s": "s",
    "model_energy_per_step_j": "j",
    "model_specific_resistance": "sr",
    "model_max_abs_eig": "eig",
    "model_hazard": "rate",
    "model_mfpt_steps": "steps",
    "model_no_gait_reason": "text",
    "fall_reasons": "text",
    "abort_reasons": "text",
    # trials.csv extras
    "n_steps_logged": "int",
    "n_heel_strikes": "int",
    "stride_std_m_trial": "m",
    "abs_work_per_step_j": "j",
    "n_energy_steps": "int",
    "mcap_data": "text",
    # claims.csv (rig.report.claims): values of mixed units, 4 significant digits
    "claim_id": "text",
    "claim_kind": "text",
    "claim_what": "text",
    "claim_conditions": "text",
    "claim_quantity": "text",
    "paper_value": "claim",
    "tolerance": "text",
    "rig_trials": "int",
    "rig_past_steps": "int",
    "rig_value": "claim",
    "rig_ci_low": "claim",
    "rig_ci_high": "claim",
    "equivalence_p": "p",
    "equivalence_p_holm": "p",
    "model_nominal": "claim",
    "model_calibrated": "claim",
    "claim_note": "text",
    # pooled.csv (rig.report.csvfiles.POOLED_COLUMNS)
    "conditions_pooled": "int",
    "conditions_informative": "int",
    "rig_successes": "int",
    "model_launches": "int",
    "conditions_rig_below_model": "int",
    "conditions_rig_above_model": "int",
    "conditions_rig_equal_model": "int",
    "sign_test_p": "p",
    "mh_odds_ratio_rig_over_model": "coef",
    "mh_odds_ratio_ci_low": "coef",
    "mh_odds_ratio_ci_high": "coef",
    "mh_odds_ratio_ci_method": "text",
    "cmh_chi2_1df": "coef",
    "cmh_p": "p",
    "breslow_day_tarone_chi2": "coef",
    "breslow_day_df": "int",
    "breslow_day_p": "p",
}


_KIND_NAMES = frozenset({"int", "bool", "text", "p", *_FLOAT_FORMATS})


def kind_of(column: str) -> str:
    """The column's kind; a kind's own name stands for itself (e.g. ``coef``)."""
    if column in KINDS:
        return KINDS[column]
    return column if column in _KIND_NAMES else "text"


def csv_text(value: Any) -> str:
    """A value as its CSV cell (full precision)."""
    if isinstance(value, np.generic):
        value = value.item()  # numpy scalars as Python's
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _missing(value: Any) -> bool:
    """None, an empty text or a float nan: nothing to show."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or value == "":
        return True
    return isinstance(value, float) and math.isnan(value)


def display(column: str, value: Any) -> str:
    """A value as the pages show it in ``column``: never Python's ``None``, ``nan`` or
    ``inf`` (a missing value of any kind is "–", an infinite one "∞")."""
    kind = kind_of(column)
    if _missing(value):
        return DASH
    if kind == "bool":
        return "yes" if value else "no"
    if kind == "text":
        return str(value)
    v = float(value)
    if kind == "int":
        return str(int(v)) if math.isfinite(v) else ("∞" if v > 0 else "-∞")
    if math.isinf(v):
        return "∞" if v > 0 else "-∞"
    if kind == "p":
        return "<0.001" if v < 0.001 else f"{v:.3f}"
    if kind == "steps" and abs(v) >= 100:
        return _steps(v)
    return _FLOAT_FORMATS[kind].format(v)


def _steps(v: float) -> str:
    """A step count of 100 or more to 3 significant digits ("191", "6.60e+03"): a mean first
    passage's interval end of 6595.6 steps is not known to a tenth of a step, and "6600"
    would claim a unit of one."""
    return f"{v:.0f}" if abs(v) < 999.5 else f"{v:.2e}"


def from_csv(column: str, text: str) -> Any:
    """A CSV cell back as a value (the inverse of ``csv_text`` for this column's kind)."""
    kind = kind_of(column)
    if kind == "text":
        return text
    if text == "":
        return None
    if kind == "bool":
        return {"True": True, "False": False}[text]
    if kind == "int":
        return int(text)
    return float(text)


def display_csv(column: str, text: str) -> str:
    """What the pages show for this CSV cell."""
    return display(column, from_csv(column, text))
