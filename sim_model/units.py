"""The project's one naming rule for quantities: a field's name ends in its unit.

``l_6_m`` is in metres, ``theta1_dot_rad_s`` in rad/s, ``K_P_1_s2`` in 1/s^2. Whatever
shows a field with its unit (the protocol checker's messages, the MCAP schemas, the
report's columns) asks ``unit_of``, so the rule lives here once.
"""

from __future__ import annotations

#: Name suffix -> unit. Matched longest suffix first.
SUFFIXES: dict[str, str] = {
    "_kg_m2": "kg m^2",
    "_m_s2": "m/s^2",
    "_1_s2": "1/s^2",
    "_rad_s": "rad/s",
    "_m_s": "m/s",
    "_1_s": "1/s",
    "_ppm": "ppm",
    "_rad": "rad",
    "_kg": "kg",
    "_hz": "Hz",
    "_m": "m",
    "_s": "s",
    "_N": "N",
    "_n": "N",
    "_j": "J",
}
_BY_LENGTH = sorted(SUFFIXES.items(), key=lambda kv: -len(kv[0]))


def unit_of(name: str) -> str:
    """The unit a field name ends in (``l_6_m`` -> ``m``); empty if it declares none."""
    for suffix, unit in _BY_LENGTH:
        if name.endswith(suffix):
            return unit
    return ""
