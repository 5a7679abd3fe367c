"""Stream recorded trials into a LiveDashboard, at their original pace or as fast as possible.

A trial file holds every record the runner gave its sinks, so replaying is driving the
same ``TrialSink`` calls (``stream_trial``) in the recorded order: the dashboard derives
the contact point and the CAN health from them as it does live.
"""

from __future__ import annotations

import heapq
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rig.live.dashboard import LiveDashboard
from rig.live.sinks import DashboardError, SinkSpec, alternatives
from rig.records import TrialLog, TrialSink
from sim_model.params import WalkerParams, resolve_name

#: Longest pause kept between two trials when replaying at the original pace (s).
MAX_GAP_S = 0.5


def params_of(log: TrialLog, base: WalkerParams | None = None) -> WalkerParams:
    """The trial's walker: as the file recorded it, else ``base`` (default: Table I) with
    the condition's parameters (a file from before the walker was recorded)."""
    if log.params is not None and base is None:
        return log.params
    p = base or WalkerParams()
    info = log.info
    changes: dict[str, Any] = {"m_c_kg": info.m_c_kg, "l_6_m": info.l_6_m}
    changes["theta_c_rad"] = info.theta_c_rad
    for k, v in (info.overrides or {}).items():
        try:
            name = resolve_name(k)
        except KeyError:
            continue
        if isinstance(v, int | float | str):
            changes[name] = v
    try:
        return p.replace(**changes)
    except (TypeError, ValueError):
        return p.replace(m_c_kg=info.m_c_kg, l_6_m=info.l_6_m, theta_c_rad=info.theta_c_rad)


def _timeline(log: TrialLog) -> Iterator[tuple[float, int, str, Any]]:
    """Every record as (host time, order, kind, record), sorted by host time: frames
    first at a tie, then states, commands, heel strikes (each with its step), events."""
    dt = 0.0
    if log.states:
        dt = log.states[0].t_host_s - log.states[0].t_trial_s
    steps = {s.index: s for s in log.steps}
    streams: list[Iterable[tuple[float, int, str, Any]]] = [
        ((f.t_host_s, 0, "frame", f) for f in log.frames),
        ((s.t_host_s, 1, "state", s) for s in log.states),
        ((c.t_host_s, 2, "command", c) for c in log.commands),
        ((h.t_host_s, 3, "heel_strike", (h, steps.get(h.step_index))) for h in log.heel_strikes),
        ((e.t_host_s, 5, "event", e) for e in log.events),
    ]
    # steps come right after their heel strike; those without one at their trial time
    struck = {h.step_index for h in log.heel_strikes}
    streams.append((s.t_trial_s + dt, 4, "step", s) for s in log.steps if s.index not in struck)
    return heapq.merge(*(sorted(x, key=lambda r: (r[0], r[1])) for x in streams))


def stream_trial(
    sinks: list[TrialSink],
    log: TrialLog,
    *,
    realtime: bool,
    params: WalkerParams | None = None,
    sleep: Callable[[float], None] = time.sleep,
    stopped: Callable[[], bool] = lambda: False,
) -> None:
    """Feed one trial to ``sinks`` through the TrialSink calls, in time order: begin, its
    records, end (if it finished). ``stopped`` ends it early (a dashboard that failed)."""
    p = params or params_of(log)
    for sink in sinks:
        sink.begin(log.info, p)
    wall0 = time.monotonic()
    t_first: float | None = None
    for t, _, kind, rec in _timeline(log):
        if stopped():
            return  # nothing goes anywhere any more
        if t_first is None:
            t_first = t
        if realtime and kind != "frame":
            ahead = (t - t_first) - (time.monotonic() - wall0)
            if ahead > 0.002:
                sleep(ahead)
        if kind == "heel_strike":
            h, step = rec
            for sink in sinks:
                sink.heel_strike(h)
                if step is not None:
                    sink.step(step)
        else:
            for sink in sinks:
                getattr(sink, kind)(rec)
    if log.result is not None:
        for sink in sinks:
            sink.end(log.result)


def iter_logs(paths: Iterable[Path | str]) -> Iterator[TrialLog]:
    """Trial logs of MCAP files and session directories (a session's trials in order)."""
    from rig.session import load_session
    from rig.trialfile import read_trial

    for path in map(Path, paths):
        if path.is_dir():
            session = load_session(path)
            rows = session.trials
            if rows:
                for row in rows:
                    yield session.read(row)
            else:  # no index (killed early): every trial file, by name
                for f in sorted((path / "trials").glob("*.mcap")):
                    yield read_trial(f)
        else:
            yield read_trial(path)


def duration_of(log: TrialLog) -> float:
    """How long the trial lasted (s): its result's duration, else its last sample's time."""
    if log.result is not None and np.isfinite(log.result.duration_s):
        return float(log.result.duration_s)
    return max((s.t_trial_s for s in log.states), default=0.0)


class ReplayProgress:
    """Trial k/N (label, duration) on stderr: a rich progress bar on a terminal, else one
    plain line per trial."""

    def __init__(self, total: int, stream: Any = None):
        from rich.console import Console

        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.console = Console(file=self.stream)
        self.bar: Any = None
        if self.console.is_terminal:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn())  # fmt: skip
            self.bar = Progress(*columns, console=self.console, transient=False)
            self.task = self.bar.add_task("replaying", total=total)
            self.bar.start()

    def trial(self, k: int, log: TrialLog) -> None:
        """Trial k (1-based) starts."""
        info = log.info
        text = (
            f"trial {k}/{self.total}: {info.condition_label} "
            f"(trial {info.trial}, {duration_of(log):.1f} s)"
        )
        if self.bar is not None:
            self.bar.update(self.task, description=text, completed=k - 1)
        else:
            print(f"replaying {text}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=self.total)
            self.bar.stop()
            self.bar = None


def replay(
    paths: Iterable[Path | str],
    sinks: SinkSpec,
    realtime: bool = True,
    *,
    base: WalkerParams | None = None,
    name: str | None = None,
    keep_serving: Callable[[LiveDashboard], None] | None = None,
    progress: bool | None = None,
) -> int:
    """Stream recorded trials (MCAP files, or session directories) into a dashboard.

    ``keep_serving``, if given, is called with the dashboard once every trial is streamed
    and before it closes (a served dashboard goes away on close): e.g. wait for Ctrl-C so
    a viewer can still connect. ``progress`` (default: when ``realtime``) shows trial k/N
    on stderr. Returns the number of trials streamed.

    The dashboard is the replay's only output, so it must work: it starts before the
    files are read (a viewer that cannot start fails at once), and a failure raises
    ``DashboardError`` (one line) at the start or as soon as it is seen."""
    paths = list(paths)
    dash = LiveDashboard(sinks, required=True)
    bar: ReplayProgress | None = None
    try:
        logs = list(iter_logs(paths))
        labels: list[str] = []
        for log in logs:
            if log.info.condition_label not in labels:
                labels.append(log.info.condition_label)
        bar = ReplayProgress(len(logs)) if (realtime if progress is None else progress) else None
        dash.begin_session(name or ", ".join(Path(p).name for p in paths), labels)
        for i, log in enumerate(logs):
            if realtime and i:
                time.sleep(MAX_GAP_S)
            _check(dash)
            if bar is not None:
                bar.trial(i + 1, log)
            stream_trial(
                [dash],
                log,
                realtime=realtime,
                params=params_of(log, base),
                stopped=lambda: dash.stopped is not None,
            )
        if bar is not None:
            bar.close()
            bar = None
        dash.flush()
        _check(dash)
        if keep_serving is not None:
            keep_serving(dash)
    finally:
        if bar is not None:
            bar.close()
        dash.close()
    _check(dash)
    return len(logs)


def _check(dash: LiveDashboard) -> None:
    """Raise DashboardError if the dashboard has stopped."""
    if dash.stopped is not None:
        raise DashboardError("the dashboard stopped", dash.stopped, alternatives(dash.sinks))
