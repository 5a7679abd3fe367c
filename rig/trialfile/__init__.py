"""One MCAP file per trial: its format (``schema``), its writer and its reader, side by side.

``TrialRecorder`` writes a trial as it happens (a ``rig.records.TrialSink``);
``read_trial`` gives it back as records, ``trial_arrays`` as numpy columns.
"""

from rig.trialfile.reader import read_metadata, read_trial, trial_arrays
from rig.trialfile.schema import (
    CHANNELS,
    META_PARAMS,
    META_RESULT,
    META_SOFTWARE,
    META_TRIAL,
    TrialFileError,
    json_schema,
)
from rig.trialfile.writer import CHUNK_SIZE, RESERVE_BYTES, TrialRecorder

__all__ = [
    "CHANNELS",
    "CHUNK_SIZE",
    "META_PARAMS",
    "META_RESULT",
    "META_SOFTWARE",
    "META_TRIAL",
    "RESERVE_BYTES",
    "TrialFileError",
    "TrialRecorder",
    "json_schema",
    "read_metadata",
    "read_trial",
    "trial_arrays",
]
