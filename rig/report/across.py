"""``rig compare S1 S2 ...``: one report across sessions, conditions matched by parameters.

A lab repeats a protocol: another day, another floor, after a repair, or the virtual robot
beside the real one. What it asks is whether the same condition walked as often: the
same walker and controller (every ``WalkerParams`` field of the condition, whatever its
label or number in each protocol) is one row, with each session's successes of its
finished trials (aborts are rig faults, not walks) and their Wilson interval, and each
later session against the first (the reference): the difference with Newcombe's
interval, the conditional odds ratio and Fisher's two-sided exact test, Holm-corrected
over all pairs. A condition only some sessions ran is listed with the others empty.
Sessions whose success criteria differ are compared anyway, with a warning: their rates
count different things.

Written to the output folder: index.html (self-contained), report.md, across.csv (one row
per condition and session), pairs.csv (one row per condition and later session) and
success.png.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.atomic import atomic_write_text
from rig.errors import EXIT_USAGE
from rig.protocol import protocol_from_resolved
from rig.report.build import ReportError
from rig.report.csvfiles import csv_string
from rig.report.tables import SHOWN, Column, Table
from rig.session import SessionError, load_session
from rig.stats import RateComparison, compare_rates, holm, wilson_interval

#: Sessions one comparison takes at most (one colour and one column each).
MAX_SESSIONS = 10
ALPHA = 0.05
ACROSS_COLUMNS = (
    "condition", "label", "session", "successes", "trials", "rate", "ci_low", "ci_high",
    "median_steps",
)  # fmt: skip
PAIR_COLUMNS = (
    "condition", "label", "session", "reference", "difference", "diff_ci_low", "diff_ci_high",
    "odds_ratio", "odds_ci_low", "odds_ci_high", "test", "p_value", "p_holm",
)  # fmt: skip


@dataclass(frozen=True)
class Counts:
    """One condition in one session: its finished trials."""

    successes: int
    trials: int
    steps: tuple[int, ...]
    """Heel strikes reached, per finished trial."""

    @property
    def rate(self) -> float:
        return self.successes / self.trials if self.trials else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.trials)

    @property
    def median_steps(self) -> float:
        s = sorted(self.steps)
        if not s:
            return math.nan
        mid = len(s) // 2
        return float(s[mid]) if len(s) % 2 else (s[mid - 1] + s[mid]) / 2


@dataclass(frozen=True)
class SessionCounts:
    name: str
    dir: Path
    criterion: str
    """The success criterion, as the protocol states it (compared across sessions)."""
    by_walker: dict[tuple, tuple[str, Counts]]
    """The condition's walker (its WalkerParams as a tuple) -> (label, counts)."""


@dataclass(frozen=True)
class Matched:
    """One walker and controller, across the sessions."""

    number: int
    label: str
    """The first session's label that has it."""
    counts: tuple[Counts | None, ...]
    """Per session, in the given order (None: not in that session)."""


@dataclass
class Pair:
    condition: Matched
    session: int
    """The later session's index (0 is the reference)."""
    stats: RateComparison
    p_holm: float = math.nan


@dataclass(frozen=True)
class Across:
    sessions: tuple[SessionCounts, ...]
    conditions: tuple[Matched, ...]
    pairs: tuple[Pair, ...]
    warnings: tuple[str, ...]


def session_counts(dir: Path) -> SessionCounts:
    """A session's finished trials per condition walker (reads session.yaml and trials.csv
    only: no trial file is opened). ReportError (exit 2) if ``dir`` is not a session."""
    try:
        session = load_session(Path(dir))
    except SessionError as e:
        raise ReportError(str(e), status=EXIT_USAGE) from None
    if "protocol" not in session.meta:
        raise ReportError(f"{dir}: session.yaml has no protocol; not a rig session", EXIT_USAGE)
    protocol = protocol_from_resolved(session.meta["protocol"])
    rows: dict[int, list] = {}
    for row in session.trials:
        if row.outcome in ("success", "fall"):
            rows.setdefault(row.condition, []).append(row)
    out: dict[tuple, tuple[str, Counts]] = {}
    for c in protocol.conditions:
        mine = rows.get(c.index, [])
        counts = Counts(
            successes=sum(r.outcome == "success" for r in mine),
            trials=len(mine),
            steps=tuple(r.steps for r in mine),
        )
        out[dataclasses.astuple(protocol.params_for(c))] = (c.label, counts)
    s = protocol.success
    criterion = f"at least {s.min_steps} steps, cap {s.max_steps}, track {s.track_length_m:g} m"
    return SessionCounts(protocol.name, Path(dir), criterion, out)


def compare_sessions(dirs: list[Path]) -> Across:
    """Match the sessions' conditions by walker and compare each later session with the
    first. ReportError (exit 2) for fewer than two sessions, more than MAX_SESSIONS, or the
    same session twice."""
    if not 2 <= len(dirs) <= MAX_SESSIONS:
        raise ReportError(
            f"rig compare takes 2 to {MAX_SESSIONS} sessions, got {len(dirs)}", EXIT_USAGE
        )
    resolved = [Path(d).resolve() for d in dirs]
    if len(set(resolved)) < len(resolved):
        raise ReportError("the same session is given twice; compare different sessions", 2)
    sessions = tuple(session_counts(Path(d)) for d in dirs)
    order: list[tuple] = []
    for s in sessions:
        order += [k for k in s.by_walker if k not in order]
    matched = tuple(
        Matched(
            number=i + 1,
            label=next(s.by_walker[k][0] for s in sessions if k in s.by_walker),
            counts=tuple(s.by_walker[k][1] if k in s.by_walker else None for s in sessions),
        )
        for i, k in enumerate(order)
    )
    pairs = []
    for m in matched:
        ref = m.counts[0]
        for j, c in enumerate(m.counts[1:], start=1):
            if ref is None or c is None or not ref.trials or not c.trials:
                continue
            stats = compare_rates(c.successes, c.trials, ref.successes, ref.trials)
            pairs.append(Pair(m, j, stats))
    adjusted, _ = holm([p.stats.p_value for p in pairs], ALPHA)
    for p, adj in zip(pairs, adjusted, strict=True):
        p.p_holm = float(adj)
    warnings = []
    if len({s.criterion for s in sessions}) > 1:
        crits = "; ".join(f"{s.dir.name}: {s.criterion}" for s in sessions)
        warnings.append(f"the sessions' success criteria differ, so their rates count "
                        f"different things ({crits})")  # fmt: skip
    if not pairs:
        warnings.append("no condition was run, with finished trials, in the first session and "
                        "another one: nothing to compare")  # fmt: skip
    return Across(sessions, matched, tuple(pairs), tuple(warnings))


def _num(x: float, digits: int = 3) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def across_rows(a: Across) -> list[dict[str, Any]]:
    """across.csv: one row per condition and session that ran it."""
    out = []
    for m in a.conditions:
        for s, c in zip(a.sessions, m.counts, strict=True):
            if c is None:
                continue
            lo, hi = c.interval
            out.append({
                "condition": m.number, "label": m.label, "session": s.dir.name,
                "successes": c.successes, "trials": c.trials, "rate": c.rate,
                "ci_low": lo, "ci_high": hi, "median_steps": c.median_steps,
            })  # fmt: skip
    return out


def pair_rows(a: Across) -> list[dict[str, Any]]:
    """pairs.csv: one row per condition and later session, against the first."""
    ref = a.sessions[0].dir.name
    return [
        {
            "condition": p.condition.number, "label": p.condition.label,
            "session": a.sessions[p.session].dir.name, "reference": ref,
            "difference": p.stats.difference, "diff_ci_low": p.stats.diff_ci_low,
            "diff_ci_high": p.stats.diff_ci_high, "odds_ratio": p.stats.odds.estimate,
            "odds_ci_low": p.stats.odds.ci_low, "odds_ci_high": p.stats.odds.ci_high,
            "test": p.stats.test, "p_value": p.stats.p_value, "p_holm": p.p_holm,
        }
        for p in a.pairs
    ]  # fmt: skip


def tables(a: Across) -> list[Table]:
    """The pages' tables: the rates side by side, and the pairs."""
    cols = [Column("condition", "#"), Column("label", "condition")]
    cols += [Column(f"s{i}", s.dir.name) for i, s in enumerate(a.sessions)]
    rates = []
    for m in a.conditions:
        shown = {"condition": str(m.number), "label": m.label}
        for i, c in enumerate(m.counts):
            if c is None:
                shown[f"s{i}"] = "not run"
            else:
                lo, hi = c.interval
                shown[f"s{i}"] = f"{c.successes}/{c.trials} ({_num(lo, 2)}-{_num(hi, 2)})"
        rates.append({SHOWN: shown})
    first = a.sessions[0].dir.name
    rates_note = (
        "Successes of the finished trials (aborts left out) and the 95 % Wilson interval; "
        "a condition is one walker and controller (every parameter equal), whatever its "
        f"label in each protocol. The reference is the first session, {first}."
    )
    pcols = [Column(k, h) for k, h in (
        ("condition", "#"), ("label", "condition"), ("session", "session"),
        ("difference", "difference (95 % Newcombe)"), ("odds", "odds ratio (95 % exact)"),
        ("p", "Fisher p"), ("p_holm", "Holm p"),
    )]  # fmt: skip
    prow = []
    for p in a.pairs:
        s = p.stats
        prow.append({SHOWN: {
            "condition": str(p.condition.number), "label": p.condition.label,
            "session": a.sessions[p.session].dir.name,
            "difference": f"{s.difference:+.3f} ({s.diff_ci_low:+.3f} .. {s.diff_ci_high:+.3f})",
            "odds": f"{_num(s.odds.estimate, 2)} ({_num(s.odds.ci_low, 2)} .. "
                    f"{_num(s.odds.ci_high, 2)})",
            "p": _num(s.p_value, 4), "p_holm": _num(p.p_holm, 4),
        }})  # fmt: skip
    pairs_note = (
        f"Each later session's rate minus {first}'s, the conditional odds ratio (its exact "
        "interval) and Fisher's two-sided exact test, Holm-corrected over every pair."
    )
    return [
        Table("rates", "Success rates by session", cols, rates, rates_note),
        Table("pairs", f"Against the first session ({first})", pcols, prow, pairs_note),
    ]


def plot_rates(a: Across, path: Path) -> None:
    """Each condition's rate per session with its Wilson interval, sessions side by side."""
    from rig.report.plots import COLOURS, _figure, _legend_outside, _wrap

    n = len(a.sessions)
    width = max(6.0, 0.9 * len(a.conditions) * max(1, n / 2) + 2.5)
    with _figure(path, figsize=(min(width, 16.0), 4.2)) as (fig, ax):
        for i, s in enumerate(a.sessions):
            xs, ys, lo, hi = [], [], [], []
            for k, m in enumerate(a.conditions):
                c = m.counts[i]
                if c is None or not c.trials:
                    continue
                cl, ch = c.interval
                xs.append(k + (i - (n - 1) / 2) * 0.7 / n)
                ys.append(c.rate)
                lo.append(c.rate - cl)
                hi.append(ch - c.rate)
            ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", capsize=3, color=COLOURS[i % 10],
                        label=s.dir.name)  # fmt: skip
        ax.set_xticks(range(len(a.conditions)))
        ax.set_xticklabels([_wrap(f"{m.number}: {m.label}") for m in a.conditions], fontsize=8)
        ax.set_ylim(-0.03, 1.03)
        ax.set_ylabel("success rate (95 % Wilson)")
        ax.set_title("Success rate by condition and session", loc="left")
        _legend_outside(ax)


@dataclass(frozen=True)
class AcrossFiles:
    out: Path
    index_html: Path
    report_md: Path
    across_csv: Path
    pairs_csv: Path
    figure: Path
    across: Across


def write_across(dirs: list[Path], out: Path) -> AcrossFiles:
    """Compare the sessions and write the folder ``out``."""
    from html import escape

    from rig.report.html import CSS, _img, table_html
    from rig.report.markdown import table_md
    from rig.report.plots import Figure

    a = compare_sessions(dirs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    across_csv, pairs_csv = out / "across.csv", out / "pairs.csv"
    atomic_write_text(across_csv, csv_string(ACROSS_COLUMNS, across_rows(a)))
    atomic_write_text(pairs_csv, csv_string(PAIR_COLUMNS, pair_rows(a)))
    fig = out / "success.png"
    plot_rates(a, fig)
    tabs = tables(a)
    names = ", ".join(s.dir.name for s in a.sessions)
    warn = "".join(f"<li>{escape(w)}</li>" for w in a.warnings)
    caption = "Each condition's success rate per session, with its 95 % Wilson interval."
    html = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>walker-rig: {escape(names)}"
        f"</title><style>{CSS}</style></head><body><h1>Sessions compared</h1>"
        f"<p>{escape(names)}</p>"
        + (f'<ul class="warnings">{warn}</ul>' if warn else "")
        + "".join(table_html(t) for t in tabs)
        + _img(out, Figure(fig.name, "success rate by session", caption))
        + "</body></html>\n"
    )
    index = out / "index.html"
    atomic_write_text(index, html)
    md = [f"# Sessions compared: {names}", ""]
    md += [f"- warning: {w}" for w in a.warnings] + ([""] if a.warnings else [])
    md += [table_md(t) for t in tabs]
    md += ["![success rate by session](success.png)", ""]
    report_md = out / "report.md"
    atomic_write_text(report_md, "\n".join(md))
    return AcrossFiles(out, index, report_md, across_csv, pairs_csv, fig, a)
