"""``name=value`` settings of a dataclass, as the command line gives them.

``rig virtual-board --inject drop=0.01,bounce=1`` (FaultPlan) and ``--realism
can_latency_s=5e-4`` (Realism) share one parser, so both say the same thing about a
bad item.
"""

from __future__ import annotations

import dataclasses


def parse_settings(cls: type, items: list[str], option: str) -> dict[str, float | int]:
    """``["a=1,b=2", "c=3"]`` -> {field: number} for dataclass ``cls``.

    ValueError, in one line naming ``option`` and the item, for a missing ``=``, an
    unknown field (with the valid ones) or a value that is not a number.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    changes: dict[str, float | int] = {}
    for item in items:
        for part in filter(None, (s.strip() for s in item.split(","))):
            name, sep, value = part.partition("=")
            name = name.strip()
            if not sep:
                raise ValueError(f"{option} item {part!r} needs the form name=value")
            if name not in fields:
                raise ValueError(
                    f"{option}: unknown setting {name!r}; choose from {', '.join(fields)}"
                )
            try:
                is_int = fields[name].type in ("int", int)
                changes[name] = int(value) if is_int else float(value)
            except ValueError:
                raise ValueError(f"{option} {name}={value!r} is not a number") from None
    return changes
