"""Synthetic sessions for the report tests: session.yaml from protocols/demo.yaml, one row
per trial in trials.csv and an MCAP per trial (states, heel strikes, steps, events), written
with the real SessionWriter and TrialRecorder."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rig.backends import VirtualBackend
from rig.live import LiveDashboard, SinkSpec
from rig.protocol import Protocol, load_protocol, parse_protocol
from rig.records import HeelStrikeRecord, StateSample, Step, TrialEvent, TrialInfo, TrialResult
from rig.runner import Operator, SessionRunner
from rig.session import SessionWriter, trial_relpath
from rig.trialfile import TrialRecorder

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "protocols" / "demo.yaml"

LAUNCH_S = 0.5
PERIOD_S = 0.5
STRIDE_M = 0.3
STATE_HZ = 100.0

#: (l1, l2, u1, u2) at trial time t.
Motion = Callable[[float], tuple[float, float, float, float]]


def pumping(t: float) -> tuple[float, float, float, float]:
    """Legs pumping at the step frequency, forces in phase with the velocity."""
    w = 2 * math.pi / PERIOD_S
    return (
        0.30 + 0.02 * math.sin(w * t),
        0.30 - 0.02 * math.sin(w * t),
        5.0 + 20.0 * math.cos(w * t),
        5.0 - 20.0 * math.cos(w * t),
    )


def linear(force_n: float, rate_m_s: float) -> Motion:
    """Leg 1 extends at a constant rate against a constant force; leg 2 idle. Net work per
    step: force_n * rate_m_s * period."""
    return lambda t: (0.30 + rate_m_s * t, 0.30, force_n, 0.0)


@dataclass(frozen=True)
class TrialSpec:
    """One trial to fabricate."""

    outcome: str = "success"
    reason: str = ""
    steps: int | None = None
    states: bool = True
    mcap: str = "ok"
    """``ok``, ``missing`` (file deleted) or ``unfinished`` (no result record)."""
    motion: Motion = pumping


_DEFAULTS = {
    "success": ("max_steps", 12),
    "fall": ("step_timeout", 3),
    "abort": ("board_fault", 2),
}
_SHORT = {"s": "success", "f": "fall", "a": "abort"}


def spec(x: str | TrialSpec) -> TrialSpec:
    """'s', 'f', 'a' (or the full outcome) as a TrialSpec with plausible defaults."""
    return x if isinstance(x, TrialSpec) else TrialSpec(outcome=_SHORT.get(x, x))


def periods(trial: int, n: int) -> list[float]:
    """Deterministic, slightly varying periods (s)."""
    return [PERIOD_S + 0.01 * math.sin(1.7 * trial + 0.9 * k) for k in range(n)]


def strides(trial: int, n: int) -> list[float]:
    return [STRIDE_M + 0.01 * math.cos(1.3 * trial + 0.7 * k) for k in range(n)]


def demo_protocol() -> Protocol:
    return load_protocol(DEMO)


#: Four conditions whose index order is neither their mass order (0.1 kg before 0.05 kg) nor
#: their labels' sorted order, the last without a counterweight (its default label names the
#: preset's l_6 and theta_c, which mean nothing there).
MIXED = """
name: mixed
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 12}
conditions:
  list:
    - {m_c: 0.1, l_6: 0.17, theta_c: 1.18}
    - {m_c: 0.1, l_6: 0.10, theta_c: 1.18}
    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}
    - {m_c: 0.0}
repetitions: 2
order: randomized-blocks
seed: 7
launch: {spread: nominal}
model: {trials: 20}
"""


def mixed_protocol(max_steps: int | None = 12) -> Protocol:
    """``MIXED``, with another ``success.max_steps`` (None: the protocol's default cap)."""
    limit = "null" if max_steps is None else str(max_steps)
    return parse_protocol(MIXED.replace("max_steps: 12", f"max_steps: {limit}"), file="mixed.yaml")


def _write_trial(w: SessionWriter, info: TrialInfo, s: TrialSpec) -> None:
    reason, default_steps = _DEFAULTS[s.outcome]
    reason = s.reason or reason
    n = default_steps if s.steps is None else s.steps
    ps, ss = periods(info.trial, n), strides(info.trial, n)
    t_strikes = [LAUNCH_S + sum(ps[: k + 1]) for k in range(n)]
    t_end = (t_strikes[-1] if n else LAUNCH_S) + 0.3
    path = w.prepare_trial_path(info.trial, info.attempt)
    rec = TrialRecorder.open(path, info, {"version": "test", "backend": "synthetic"})
    rec.event(TrialEvent(0.0, 0.0, "arm"))
    rec.event(TrialEvent(LAUNCH_S, LAUNCH_S, "launch"))
    strike_i = 0
    n_samples = int(round(t_end * STATE_HZ)) + 1
    for i in range(n_samples):
        t = i / STATE_HZ
        while strike_i < n and t_strikes[strike_i] <= t:
            ts = t_strikes[strike_i]
            leg = 2 if strike_i % 2 == 0 else 1
            rec.heel_strike(HeelStrikeRecord(ts, ts, ts, ts, leg, strike_i + 1, strike_i))
            rec.step(Step(strike_i, leg, ts, ps[strike_i], ss[strike_i], ts))
            strike_i += 1
        if s.states:
            l1, l2, u1, u2 = s.motion(t)
            rec.state(StateSample(t, t, l1, l2, 0.0, u1, u2, 0.1, -0.1, 0.0, 0.0, 1))
    rec.event(TrialEvent(t_end, t_end, s.outcome, reason))
    distance = sum(ss)
    walk_s = (t_strikes[-1] - LAUNCH_S) if n else 0.0
    result = TrialResult(
        outcome=s.outcome,
        reason=reason,
        steps=n,
        distance_m=distance,
        duration_s=t_end,
        mean_speed_m_s=distance / walk_s if walk_s > 0 else math.nan,
        mean_stride_m=distance / n if n else math.nan,
    )
    if s.mcap == "unfinished":
        rec.finish(None)
    else:
        rec.finish(result)
    if s.mcap == "missing":
        path.unlink()
    w.append_trial(info, result, trial_relpath(info.trial, info.attempt))


def make_session(
    dir: Path,
    outcomes: dict[int, list[str | TrialSpec]] | None = None,
    protocol: Protocol | None = None,
    order: list[int] | None = None,
    meta: dict[str, object] | None = None,
) -> Path:
    """A session in ``dir``: condition index (1-based) -> the trials to fabricate, in order.
    ``outcomes`` None: an empty session (session.yaml and an empty trials.csv).

    ``order``: the condition of each trial in the order they ran (e.g. randomized blocks,
    ``[3, 1, 2, 2, 3, 1]``), each taking its condition's next trial from ``outcomes``;
    default: every trial of the first condition, then the second's... ``meta``: session.yaml
    keys to replace (None: leave the key out)."""
    protocol = protocol or demo_protocol()
    outcomes = outcomes or {}
    dir = Path(dir)
    w = SessionWriter(dir)
    doc: dict[str, object] = {
        "protocol": protocol.resolved(),
        "software_version": "test",
        "backend": "synthetic",
        "seed": protocol.seed,
        "session_id": dir.name,
        "created": "2026-12-13T14:25:01",
    }
    for key, value in (meta or {}).items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    w.write_session(doc)
    if order is None:
        order = [index for index, specs in outcomes.items() for _ in specs]
    if sorted(order) != sorted(i for i, specs in outcomes.items() for _ in specs):
        raise ValueError(f"order {order} does not run each trial of {outcomes} once")
    done: dict[int, int] = {}
    for trial, index in enumerate(order, start=1):
        cond = protocol.conditions[index - 1]
        rep = done[index] = done.get(index, 0) + 1
        info = TrialInfo(
            trial=trial,
            condition=cond.index,
            condition_label=cond.label,
            overrides=dict(cond.overrides),
            m_c_kg=cond.m_c_kg,
            l_6_m=cond.l_6_m,
            theta_c_rad=cond.theta_c_rad,
            repetition=rep,
            seed=1000 + trial,
        )
        _write_trial(w, info, spec(outcomes[index][rep - 1]))
    return dir


PAPER = ROOT / "protocols" / "paper_model1_vs_model2.yaml"


def paper_protocol(model_trials: int = 20) -> Protocol:
    """The paper's Model 1 against Model 2 protocol, with fewer model launches."""
    text = PAPER.read_text().replace("model: {trials: 2000}", f"model: {{trials: {model_trials}}}")
    return parse_protocol(text, file="paper.yaml")


def record_virtual_session(text: str, dir: Path, file: str = "protocol.yaml") -> Path:
    """Run the protocol ``text`` on the virtual robot (no dashboard, auto operator) into
    ``dir``: a real session, for the tests that need the robot's own trials."""
    protocol = parse_protocol(text, file=file)
    SessionRunner(
        protocol,
        VirtualBackend(protocol),
        Path(dir),
        operator=Operator(auto=True),
        dashboard=LiveDashboard(SinkSpec.off()),
        software_version="test",
    ).run()
    return Path(dir)
