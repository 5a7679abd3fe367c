"""A host (BoardClient + GaitController) and the virtual robot in lockstep, for driver tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from drivers.board_client import BoardClient, HeelStrikeEvent
from drivers.codec import BoardStateCode
from drivers.plausibility import Plausibility
from drivers.virtual.faults import FaultPlan
from drivers.virtual.lockstep import Lockstep, open_lockstep
from drivers.virtual.realism import Realism
from rig.controller import GaitController
from sim_model.launch import SPREADS
from sim_model.params import MODEL2, WalkerParams


@dataclass
class Rig:
    ls: Lockstep
    client: BoardClient
    ctl: GaitController
    params: WalkerParams
    accepted: list[HeelStrikeEvent] = field(default_factory=list)
    frames: list[tuple[float, str, int, bytes, str]] = field(default_factory=list)

    @property
    def board(self):
        return self.ls.board

    @property
    def clock(self):
        return self.ls.clock

    def run(self, seconds: float) -> None:
        self.clock.sleep(seconds)

    def until(self, predicate, timeout_s: float) -> bool:
        return self.client.wait_for(predicate, timeout_s)

    def arm_and_launch(self) -> None:
        c = self.client
        c.connect()
        assert self.until(lambda: c.heartbeat.state == BoardStateCode.IDLE, 0.5)
        c.arm()
        assert self.until(lambda: c.heartbeat.state == BoardStateCode.ARMED, 0.2)
        self.ctl.launch(self.clock.now())
        assert self.until(lambda: self.board.plant.walking, 0.05)


def make_rig(
    params: WalkerParams = MODEL2,
    *,
    realism: Realism | None = None,
    faults: FaultPlan | None = None,
    spread: str = "none",
    seed: int = 1,
    record: bool = False,
) -> Rig:
    ls = open_lockstep(
        params, realism=realism or Realism.ideal(), faults=faults, launch=SPREADS[spread], seed=seed
    )
    ctl = GaitController(params)
    rig = Rig(ls, None, ctl, params)  # type: ignore[arg-type]

    def on_strike(ev: HeelStrikeEvent) -> None:
        if ctl.on_heel_strike(ev).accepted:
            rig.accepted.append(ev)

    def on_frame(direction, t, fid, data, status) -> None:
        rig.frames.append((t, direction, fid, data, status))

    rig.client = BoardClient(
        ls.host_bus,
        ls.clock,
        stroke_m=(params.l_2min_m, params.l_2max_m),
        source=ctl.setpoint,
        on_heel_strike=on_strike,
        on_frame=on_frame if record else None,
        plausibility=Plausibility.of(params),  # as the rig's backends give it
    )
    return rig


@pytest.fixture
def rig_factory():
    made: list[Rig] = []

    def factory(**kw) -> Rig:
        r = make_rig(**kw)
        made.append(r)
        return r

    yield factory
    for r in made:
        r.client.close()
        r.ls.close()
