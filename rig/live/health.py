"""CAN health, from the frames alone: rates against the DBC's, rejected frames, heartbeat
gaps, command jitter, and one verdict.

The one owner of the rate-key format (``rx_0x160``, shown as ``rx BOARD_STATE``). The
dashboard feeds it every frame, live or replaying a trial file (which holds every frame
both ways), so both show the same health; every ``period_s`` of frame time it gives a
``Health`` snapshot. Rates are read against each frame's nominal rate (the DBC's
``GenMsgCycleTime``), so a 20 Hz HEARTBEAT and a 1 kHz BOARD_STATE share one axis: 1.0 is
nominal. The verdict (``verdict``) is latched for the trial, as the board's faults are: one
rejected frame or one missed heartbeat turns it to FAULT until the next trial.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass, field

from rig.records import CanFrame

PERIOD_S = 0.5
#: HOST_CMD's id: its periods are the command stream's jitter.
HOST_CMD_ID = 0x140
#: HEARTBEAT's id: a gap in it is a missed heartbeat.
HEARTBEAT_ID = 0x030
#: A periodic frame's rate is fine within these fractions of its nominal rate: one HEARTBEAT
#: missed in a 0.5 s window is 0.9, one BOARD_STATE 0.998.
RATE_LOW_FRACTION = 0.95
RATE_HIGH_FRACTION = 1.05
#: A heartbeat gap longer than this many nominal periods means at least one was missed.
HEARTBEAT_GAP_PERIODS = 1.5
#: Jitter is shown to the microsecond: below that it is the clock's arithmetic, not the link.
JITTER_RESOLUTION_MS = 1e-3


def rate_key(direction: str, arbitration_id: int) -> str:
    return f"{direction}_0x{arbitration_id:03x}"


def key_id(key: str) -> int | None:
    """The arbitration id of a rate key (None for a malformed key)."""
    try:
        return int(key.partition("_")[2], 16)
    except ValueError:
        return None


@functools.lru_cache(maxsize=256)
def frame_label(key: str) -> str:
    """A rate key ``rx_0x160`` as ``rx BOARD_STATE`` (the DBC's frame name)."""
    direction, _, fid = key.partition("_")
    try:
        from drivers.codec import default_codec

        name = default_codec().database.get_message_by_frame_id(int(fid, 16)).name
    except Exception:  # noqa: BLE001 (an unknown id keeps its number)
        return key.replace("_", " ", 1) if fid else key
    return f"{direction} {name}"


@functools.lru_cache(maxsize=1)
def nominal_rates_hz() -> dict[int, float]:
    """Each periodic frame's nominal rate by id, from the DBC's cycle times (event frames,
    which have none, are absent)."""
    from drivers.codec import default_codec

    return {
        m.frame_id: 1000.0 / m.cycle_time for m in default_codec().database.messages if m.cycle_time
    }


@dataclass(frozen=True)
class Health:
    t_host_s: float
    """The end of the window (session clock)."""
    rates_hz: dict[str, float]
    """Frames per second in the window, by rate key (0 for a frame seen earlier in the
    trial and silent in this window)."""
    nominal_hz: dict[str, float]
    """The DBC's rate of each periodic frame in ``rates_hz`` (event frames are absent)."""
    counts: dict[str, int]
    """Frames so far in the trial, by rate key."""
    rejected: dict[str, int]
    """Rejected frames so far in the trial, by reason."""
    jitter_p99_ms: float
    """99th percentile of |command period - the window's median period|, to the us."""
    heartbeat_gap_ms: float
    """The longest time without a HEARTBEAT in the window (nan before the first one)."""
    heartbeats_missed: int
    """Heartbeats missed so far in the trial (a gap of k nominal periods misses k - 1)."""
    heartbeat_age_ms: float = math.nan
    """Since the last HEARTBEAT, at the window's end: an overdue one is not yet counted
    as missed (it may still come), but it is a fault already."""

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def fraction(self, key: str) -> float | None:
        """The window's rate as a fraction of the nominal rate (None for an event frame)."""
        nominal = self.nominal_hz.get(key)
        return self.rates_hz.get(key, 0.0) / nominal if nominal else None


@dataclass(frozen=True)
class Verdict:
    """What the health says in one line, and whether the operator must look."""

    ok: bool
    text: str
    slow: list[str] = field(default_factory=list)
    """Labels of the periodic frames outside the rate thresholds in this window."""


def verdict(h: Health) -> Verdict:
    """OK, or FAULT on any rejected frame or missed heartbeat so far in the trial; frames
    off their nominal rate are named (a warning: the host's own timeouts decide aborts)."""
    slow = [
        frame_label(k)
        for k in sorted(h.nominal_hz)
        if not RATE_LOW_FRACTION <= (h.fraction(k) or 0.0) <= RATE_HIGH_FRACTION
    ]
    n = h.rejected_total
    parts = [f"{n} rejected"]
    if n:
        parts[0] += " (" + ", ".join(f"{r} {c}" for r, c in sorted(h.rejected.items())) + ")"
    missed = h.heartbeats_missed
    parts.append(f"{missed} heartbeat{'s' if missed != 1 else ''} missed")
    overdue = h.heartbeat_age_ms > HEARTBEAT_GAP_PERIODS * heartbeat_period_ms()
    if overdue:
        parts.append(f"no heartbeat for {h.heartbeat_age_ms:.0f} ms")
    if slow:
        parts.append("off rate: " + ", ".join(slow))
    ok = n == 0 and missed == 0 and not overdue
    return Verdict(ok, ("CAN OK: " if ok else "CAN FAULT: ") + ", ".join(parts), slow)


def heartbeat_period_ms() -> float:
    return 1e3 / nominal_rates_hz()[HEARTBEAT_ID]


def missed_in_gap(gap_s: float, period_s: float) -> int:
    """Heartbeats missing from a gap between two received ones."""
    if gap_s <= HEARTBEAT_GAP_PERIODS * period_s:
        return 0
    return max(1, round(gap_s / period_s) - 1)


def p99_jitter_ms(times_s: list[float]) -> float:
    """99th percentile of |period - median period| of a frame's arrival times, in ms."""
    if len(times_s) <= 2:
        return 0.0
    periods = sorted(b - a for a, b in zip(times_s, times_s[1:], strict=False))
    median = periods[len(periods) // 2]
    errors = sorted(abs(p - median) for p in periods)
    p99 = errors[min(len(errors) - 1, math.ceil(0.99 * len(errors)) - 1)] * 1e3
    return round(p99 / JITTER_RESOLUTION_MS) * JITTER_RESOLUTION_MS


@dataclass
class _Stream:
    """One frame id's arrivals: the window's count and the span of its periods."""

    last_s: float | None = None
    """The last arrival so far (kept across windows, so no period is lost at an edge)."""
    ref_s: float | None = None
    """Where the window's periods start: the last arrival before it, or its first."""
    periods: int = 0

    def add(self, t: float) -> None:
        if self.ref_s is None:
            self.ref_s = t if self.last_s is None else self.last_s
        if self.last_s is not None:
            self.periods += 1
        self.last_s = t

    def rate_hz(self, fallback_span_s: float) -> float:
        """Periods over their span: exact for a regular stream, whatever its phase."""
        if self.ref_s is None or self.last_s is None:
            return 0.0
        span = self.last_s - self.ref_s
        if self.periods == 0 or span <= 0.0:
            return 1.0 / fallback_span_s
        return self.periods / span

    def next_window(self) -> None:
        self.ref_s = None
        self.periods = 0


class CanHealth:
    """Counts frames into windows of ``period_s``; not thread-safe (the caller locks)."""

    def __init__(self, period_s: float = PERIOD_S) -> None:
        self.period_s = period_s
        self.nominal = nominal_rates_hz()
        self.restart()

    def restart(self) -> None:
        """A new trial: counts from zero, the window opens at its first frame."""
        self._start: float | None = None
        self._streams: dict[tuple[str, int], _Stream] = {}
        self._counts: Counter = Counter()
        self._rejected: Counter = Counter()
        self._tx: list[float] = []
        self._heartbeat_s: float | None = None
        self._gap_s = math.nan
        self._missed = 0

    def add(self, f: CanFrame) -> Health | None:
        """Count one frame; a snapshot when it closes a window."""
        t = f.t_host_s
        if self._start is None:
            self._start = t
        out = None
        if t >= self._start + self.period_s:
            out = self._snapshot(self._start + self.period_s)
            self._start += self.period_s * math.floor((t - self._start) / self.period_s)
        key = (f.direction, f.arbitration_id)
        self._counts[key] += 1
        if f.status != "ok":
            self._rejected[f.status] += 1
            return out
        self._streams.setdefault(key, _Stream()).add(t)
        if f.direction == "tx" and f.arbitration_id == HOST_CMD_ID:
            self._tx.append(t)
        if f.direction == "rx" and f.arbitration_id == HEARTBEAT_ID:
            self._heartbeat(t)
        return out

    def _heartbeat(self, t: float) -> None:
        if self._heartbeat_s is not None:
            gap = t - self._heartbeat_s
            self._gap_s = gap if math.isnan(self._gap_s) else max(self._gap_s, gap)
            self._missed += missed_in_gap(gap, heartbeat_period_ms() / 1e3)
        self._heartbeat_s = t

    def _snapshot(self, end: float) -> Health:
        rates: dict[str, float] = {}
        for (d, fid), s in self._streams.items():
            rates[rate_key(d, fid)] = s.rate_hz(self.period_s)
            s.next_window()
        nominal = {k: self.nominal[key_id(k)] for k in rates if key_id(k) in self.nominal}
        gap, age = self._gap_s, math.nan
        if self._heartbeat_s is not None:  # the time since the last one counts too
            age = end - self._heartbeat_s
            gap = age if math.isnan(gap) else max(gap, age)
        h = Health(
            t_host_s=end,
            rates_hz=rates,
            nominal_hz=nominal,
            counts={rate_key(d, fid): n for (d, fid), n in self._counts.items()},
            rejected=dict(self._rejected),
            jitter_p99_ms=p99_jitter_ms(self._tx),
            heartbeat_gap_ms=gap * 1e3,
            heartbeats_missed=self._missed,
            heartbeat_age_ms=age * 1e3,
        )
        self._tx.clear()
        self._gap_s = math.nan
        return h


def health_markdown(h: Health) -> str:
    """Markdown: the jitter and heartbeat gap, then one row per frame (rate against the
    DBC's, frames so far) so every point on the rate plot can be read exactly. The verdict
    itself is the light's (``verdict``)."""
    gap = "-" if math.isnan(h.heartbeat_gap_ms) else f"{h.heartbeat_gap_ms:.0f} ms"
    lines = [
        f"**{h.rejected_total} rejected**, jitter p99 **{h.jitter_p99_ms:.3f} ms**, "
        f"heartbeat gap **{gap}**",
        "",
        "| frame | Hz (DBC) | of DBC | frames |",
        "|---|---|---|---|",
    ]
    for key in sorted(set(h.rates_hz) | set(h.counts), key=lambda k: (k[:2], key_id(k) or 0)):
        frac = h.fraction(key)
        nominal = h.nominal_hz.get(key)
        lines.append(
            f"| {frame_label(key)} | {h.rates_hz.get(key, 0.0):.1f} "
            f"({f'{nominal:.0f}' if nominal else 'event'}) | "
            f"{f'{100.0 * frac:.0f} %' if frac is not None else '-'} | {h.counts.get(key, 0)} |"
        )
    return "\n".join(lines)
