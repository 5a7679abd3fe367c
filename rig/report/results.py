"""What a report holds per trial and per condition: plain records that build fills and
the tables, figures, comparisons and claims read (apart from ``rig.report.build``, so that
the modules build calls can name them without importing it back)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rig.predict import Prediction
from rig.report.descriptors import TrialDescriptors
from rig.report.labels import has_counterweight
from rig.session import TrialRow
from rig.stats import ConditionSummary, PredictiveCheck


@dataclass
class TrialEntry:
    """One finished trial: its trials.csv row and what its MCAP adds."""

    row: TrialRow
    desc: TrialDescriptors

    @property
    def finished(self) -> bool:
        """A success or a fall (an abort is a rig fault, not a walk)."""
        return self.row.outcome != "abort"


@dataclass
class ConditionResult:
    """One condition: the rig's statistics, the model's prediction and their comparison."""

    index: int
    label: str
    """The protocol's (conditions.csv, trials.csv)."""
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    summary: ConditionSummary
    prediction: Prediction | None
    calibrated: Prediction | None = None
    """The calibrated model's prediction (``--calibration``), else None."""
    held_out: bool = False
    """The calibration left this condition out of its fit."""
    total_mass_kg: float = math.nan
    p_value: float = math.nan
    p_holm: float = math.nan
    agree: bool | None = None
    """Not rejected by the Holm-corrected test (conditions.csv's old column: it does not mean
    the rates agree); None where there is no test (no finished trial, or no model)."""
    difference: float = math.nan
    """Rig rate minus model rate; with its Newcombe 95 % interval."""
    diff_ci_low: float = math.nan
    diff_ci_high: float = math.nan
    tost_p: float = math.nan
    """TOST p that |difference| >= the equivalence margin."""
    tost_p_holm: float = math.nan
    power: float = math.nan
    """Of the exact test against a difference equal to the margin (``rig.report.compare``)."""
    verdict: str = ""
    """``differs``, ``equivalent within ±M``, ``differs, within ±M``, ``inconclusive``; ""
    without a test (``rig.report.compare``)."""
    max_steps_reached: int | None = None
    """The most heel strikes a finished trial reached; None without one (not 0: nothing
    walked)."""
    shown_label: str = ""
    """The label on the pages and figures (``rig.report.labels``)."""
    steps_observed: tuple[int, ...] = ()
    """Heel strikes each finished trial reached."""
    check_nominal: PredictiveCheck | None = None
    """The step counts against the nominal model's (None without a model)."""
    check_calibrated: PredictiveCheck | None = None
    """The step counts against the calibrated model's (None without a calibration)."""

    @property
    def has_counterweight(self) -> bool:
        """False for m_c = 0, where l_6 and theta_c mean nothing."""
        return has_counterweight(self.m_c_kg)

    @property
    def ci(self) -> tuple[float, float]:
        """The interval the report shows: Jeffreys if it was asked for, else Wilson."""
        s = self.summary
        if s.jeffreys_low is not None and s.jeffreys_high is not None:
            return s.jeffreys_low, s.jeffreys_high
        return s.ci_low, s.ci_high

    @property
    def specific_resistance(self) -> float:
        """Observed energy per step / (M g mean stride), as the model defines it."""
        s = self.summary
        return s.energy_per_step_mean_j / (self.total_mass_kg * 9.81 * s.stride_mean_m)
