"""The live Rerun dashboard: ``LiveDashboard`` fed by the runner, sinks from ``--rerun``.

Importing this package does not import Rerun; a dashboard with ``--rerun off`` never does.
"""

from rig.live.dashboard import LiveDashboard
from rig.live.sinks import SinkSpec, add_arguments, from_args

__all__ = ["LiveDashboard", "SinkSpec", "add_arguments", "from_args"]
