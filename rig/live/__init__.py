"""The live Rerun dashboard: ``LiveDashboard`` fed by the runner, sinks from ``--rerun``.

Importing this package does not import Rerun, nor the dashboard itself until it is asked
for (``rig.live.sinks`` alone is enough to parse and check ``--rerun``, so a command can
refuse a sink that cannot work before its heavy imports); a dashboard with ``--rerun off``
never imports Rerun.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rig.live.sinks import SinkSpec, add_arguments, from_args

if TYPE_CHECKING:
    from rig.live.dashboard import LiveDashboard

__all__ = ["LiveDashboard", "SinkSpec", "add_arguments", "from_args"]


def __getattr__(name: str) -> Any:
    if name == "LiveDashboard":
        from rig.live.dashboard import LiveDashboard

        return LiveDashboard
    raise AttributeError(f"module 'rig.live' has no attribute {name!r}")
