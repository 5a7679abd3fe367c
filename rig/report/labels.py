"""The condition labels the report shows.

A condition without a counterweight (m_c = 0) has an arm length l_6 and angle theta_c in its
parameters (the preset's, or the grid's), but they mean nothing: no mass hangs on the arm.
The protocol's default label names them all the same (``m_c=0.0 l_6=0.17 theta_c=1.18``),
so the pages show ``m_c=0 (no counterweight)`` instead, followed by any other parameter the
label names. A label the protocol gave explicitly is the experimenter's and is shown as it
is. Should two conditions end up with the same shown label (an m_c = 0 row of a grid over
l_6), each gets its condition number, ``(#2)``, so legends stay apart.

The CSV files keep the protocol's label: it is what trials.csv's ``condition_label`` holds.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable

NO_COUNTERWEIGHT = "no counterweight"
NO_COUNTERWEIGHT_NOTE = "no counterweight (m_c = 0), so the arm's length and angle do not matter"

#: The protocol's default label (rig.protocol): m_c, l_6, theta_c, then other parameters.
_DEFAULT_LABEL = re.compile(r"^m_c=\S+ l_6=\S+ theta_c=\S+(?P<rest>( \S+=\S+)*)$")


def has_counterweight(m_c_kg: float) -> bool:
    """A mass on the arm (the protocol allows m_c >= 0 only)."""
    return m_c_kg > 0


def shown_label(index: int, label: str, m_c_kg: float) -> str:
    """One condition's label on the pages (before telling equal labels apart)."""
    if not label:
        return f"condition {index}"
    m = _DEFAULT_LABEL.match(label)
    if has_counterweight(m_c_kg) or m is None:
        return label
    return f"m_c=0 ({NO_COUNTERWEIGHT}){m['rest']}"


def shown_labels(conditions: Iterable[tuple[int, str, float]]) -> dict[int, str]:
    """Condition index -> shown label, for (index, label, m_c) of every condition; labels
    that coincide carry their condition's number."""
    first = {i: shown_label(i, label, m_c) for i, label, m_c in conditions}
    count = Counter(first.values())
    return {i: f"{s} (#{i})" if count[s] > 1 else s for i, s in first.items()}
