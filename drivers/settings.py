"""``name=value[,name=value]`` items, as the command line gives them: one parser, so that
every option says the same thing about a bad item.

``rig sim --set m_c=0.1`` (walker parameters), ``rig virtual-board --inject
drop=0.01,bounce=1`` (FaultPlan) and ``--realism can_latency_s=5e-4`` (Realism) all split
their items here; ``parse_settings`` also types them as a dataclass's numeric fields.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable


def parse_items(items: Iterable[str], option: str) -> list[tuple[str, str]]:
    """``["a=1,b=2", "c=3"]`` -> ``[("a", "1"), ("b", "2"), ("c", "3")]``, in order.

    Each item holds one or more comma-separated ``name=value`` parts (names and values
    stripped; empty parts skipped). ValueError, in one line naming ``option`` and the
    part, for a part without ``=``.
    """
    pairs = []
    for item in items:
        for part in filter(None, (s.strip() for s in item.split(","))):
            name, sep, value = part.partition("=")
            if not sep:
                raise ValueError(f"{option} item {part!r} needs the form name=value")
            pairs.append((name.strip(), value.strip()))
    return pairs


def parse_settings(cls: type, items: Iterable[str], option: str) -> dict[str, float | int]:
    """``["a=1,b=2", "c=3"]`` -> {field: number} for dataclass ``cls``.

    ValueError, in one line naming ``option`` and the item, for a missing ``=``, an
    unknown field (with the valid ones) or a value that is not a number.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    changes: dict[str, float | int] = {}
    for name, value in parse_items(items, option):
        if name not in fields:
            raise ValueError(f"{option}: unknown setting {name!r}; choose from {', '.join(fields)}")
        try:
            is_int = fields[name].type in ("int", int)
            changes[name] = int(value) if is_int else float(value)
        except ValueError:
            raise ValueError(f"{option} {name}={value!r} is not a number") from None
    return changes


__all__ = ["parse_items", "parse_settings"]
