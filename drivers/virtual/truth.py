"""What the virtual robot is that the model does not know: its hidden truth.

A real robot differs from its model: its foot radius is not quite the drawing's, its
operator's hand launches it a little too fast, every heel strike on a real floor is a
little different. A virtual robot that is the model makes "the rig agrees with the
model" circular; one with a hidden truth is a test the calibration (``rig calibrate``)
can fail. The truth sits in a protocol's ``virtual: {truth: ...}`` and in the session's
``virtual_truth.yaml``, never in what a real session holds (its ``session.yaml``), so
nothing that analyses a session can read it by accident.

    virtual:
      actuator_bandwidth_hz: 40         # the Realism fields: the board and the bus
      truth:
        R: 0.46                         # walker parameters, as a protocol writes them
        launch: {sigma_dtheta_1_rad_s: 0.5, mean_dtheta_1_rad_s: 0.1}
        disturbance: {sigma_dtheta_1_rad_s: 0.05}
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sim_model.launch import NO_DISTURBANCE, LaunchDistribution, StepDisturbance
from sim_model.params import WalkerParams, resolve_name

#: The file beside session.yaml that holds a virtual session's truth.
TRUTH_FILE = "virtual_truth.yaml"


@dataclass(frozen=True)
class VirtualTruth:
    walker: tuple[tuple[str, Any], ...] = ()
    """(walker parameter, value) pairs (paper symbols or field names) that the robot has
    instead of each condition's: the plant's mechanics, not the board's firmware. A
    tuple, so that a protocol stays hashable."""
    launch: LaunchDistribution | None = None
    """The operator's launch (None: the protocol's ``launch:``, which the model uses)."""
    disturbance: StepDisturbance = NO_DISTURBANCE
    """Every heel strike's extra change of the legs' rates."""

    @property
    def empty(self) -> bool:
        return not self.walker and self.launch is None and not self.disturbance.active

    def apply(self, params: WalkerParams) -> WalkerParams:
        """The true robot of a condition whose nominal walker is ``params``."""
        return params.replace(**dict(self.walker)) if self.walker else params

    def to_doc(self) -> dict[str, Any]:
        """Plain YAML-able data (``virtual_truth.yaml``), read back by ``from_doc``."""
        doc: dict[str, Any] = dict(self.walker)
        if self.launch is not None:
            doc["launch"] = dataclasses.asdict(self.launch)
        if self.disturbance.active:
            doc["disturbance"] = dataclasses.asdict(self.disturbance)
        return doc

    @staticmethod
    def from_doc(doc: dict[str, Any] | None) -> VirtualTruth:
        doc = dict(doc or {})
        launch = doc.pop("launch", None)
        disturbance = doc.pop("disturbance", None)
        for name in doc:
            resolve_name(name)  # KeyError naming the choices
        return VirtualTruth(
            walker=tuple(doc.items()),
            launch=LaunchDistribution(**launch) if launch is not None else None,
            disturbance=StepDisturbance(**disturbance) if disturbance else NO_DISTURBANCE,
        )


def write_truth(session_dir: Path, truth: VirtualTruth) -> Path:
    """``virtual_truth.yaml`` beside session.yaml (written once, at the session's start)."""
    path = Path(session_dir) / TRUTH_FILE
    head = "# the virtual robot's hidden truth: no analysis of this session reads it\n"
    path.write_text(head + yaml.safe_dump(truth.to_doc(), sort_keys=False))
    return path


def read_truth(session_dir: Path) -> VirtualTruth:
    """A session's truth (for a resumed virtual session), or the empty one."""
    path = Path(session_dir) / TRUTH_FILE
    if not path.exists():
        return VirtualTruth()
    return VirtualTruth.from_doc(yaml.safe_load(path.read_text()))
