"""`rig export`: a session as tidy tables (Parquet or CSV) for pandas, polars and notebooks.

``tables`` owns the tables (schemas, one trial's rows), ``writers`` the files (Parquet
and CSV side by side), ``session`` the export of a whole session, trial by trial.
"""

from rig.export.session import DEFAULT_DIR, ExportError, ExportResult, export_session, read_row
from rig.export.tables import KEY, TABLES, TRIALS, TableSpec, trial_tables
from rig.export.writers import FORMATS

__all__ = [
    "DEFAULT_DIR",
    "FORMATS",
    "KEY",
    "TABLES",
    "TRIALS",
    "ExportError",
    "ExportResult",
    "TableSpec",
    "export_session",
    "read_row",
    "trial_tables",
]
