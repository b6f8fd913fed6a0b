"""The daemon's phases before control, each a :class:`~omr_rt.daemon.loop.Phase` of the one loop.

STARTING (every board's heartbeat) -> ARMING (Clear_Errors, torque mode,
closed loop; zero torque fed meanwhile so that the boards' watchdogs stay
quiet) -> FRESH (real time: zero torque until every estimate is younger than
the age limit); then RUNNING (:mod:`omr_rt.daemon.running`). A phase that
cannot reach its goal in time raises :class:`~omr_rt.errors.ControlFault`.
"""

from __future__ import annotations

from ..errors import ControlFault
from ..realtime.clocks import Every
from .hardware import OdriveAxes
from .loop import Phase

ZERO = (0.0, 0.0, 0.0)
HEARTBEAT_REQUEST_S = 0.25  # RTR heartbeat requests while starting


class Starting(Phase):
    """Until every board has sent a heartbeat; asks for them by RTR meanwhile."""

    name = "STARTING"

    def __init__(self, hw: OdriveAxes, timeout_s: float):
        self.hw, self.timeout_s = hw, timeout_s
        self._requests = Every(HEARTBEAT_REQUEST_S)

    def tick(self, tick: int, t: float, now: float) -> None:
        missing = self.hw.missing_heartbeats()
        if not missing:
            self.over = True
            return
        if t > self.timeout_s:
            raise ControlFault(f"no heartbeat from node(s) {missing} within {self.timeout_s:g} s")
        if self._requests.due(t):
            self.hw.request_heartbeats()


class Arming(Phase):
    """Until every axis reports closed loop with no error; feeds zero torque (unless lockstep,
    where each full set of torques would advance the simulation)."""

    name = "ARMING"

    def __init__(self, hw: OdriveAxes, timeout_s: float, feed: bool):
        self.hw, self.timeout_s, self.feed = hw, timeout_s, feed

    def tick(self, tick: int, t: float, now: float) -> None:
        hw = self.hw
        if tick == 0:
            hw.activate()
        if hw.armed():
            self.over = True
            return
        if t > self.timeout_s:
            raise ControlFault(f"axes not in closed loop within {self.timeout_s:g} s: {hw.axis_states()}")
        if self.feed:
            hw.write(ZERO)


class Fresh(Phase):
    """Real time, armed: zero torque until every axis's estimate is younger than the age limit."""

    name = "FRESH"

    def __init__(self, hw: OdriveAxes, max_age_s: float):
        self.hw, self.max_age_s = hw, max_age_s
        self.timeout_s = max_age_s * 10 + 0.5

    def tick(self, tick: int, t: float, now: float) -> None:
        if self.hw.encoders_fresh(now, self.max_age_s):
            self.over = True
            return
        if t > self.timeout_s:
            raise ControlFault("no fresh encoder estimates after arming")
        self.hw.write(ZERO)
