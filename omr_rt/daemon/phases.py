"""The daemon's phases, each a :class:`~omr_rt.daemon.loop.Phase` of the one loop.

STARTING (every board's heartbeat) -> ARMING (Clear_Errors, torque mode,
closed loop; zero torque fed meanwhile so that the boards' watchdogs stay
quiet) -> FRESH (real time: zero torque until every estimate is younger than
the age limit) -> RUNNING (the control ticks). A phase that cannot reach its
goal in time raises :class:`~omr_rt.errors.ControlFault`.
"""

from __future__ import annotations

import time

from ..control.step import ControlStep
from ..errors import ControlFault
from ..logs.layout import state_record, timing_record
from .hardware import OdriveAxes
from .loop import Phase
from .safety import SafetyMonitor

ZERO = (0.0, 0.0, 0.0)
HEARTBEAT_REQUEST_S = 0.25  # RTR heartbeat requests while starting


class Starting(Phase):
    """Until every board has sent a heartbeat; asks for them by RTR meanwhile."""

    name = "STARTING"

    def __init__(self, hw: OdriveAxes, timeout_s: float):
        self.hw, self.timeout_s = hw, timeout_s
        self._next_request = 0.0

    def tick(self, tick: int, t: float, now: float) -> None:
        missing = self.hw.missing_heartbeats()
        if not missing:
            self.over = True
            return
        if t > self.timeout_s:
            raise ControlFault(f"no heartbeat from node(s) {missing} within {self.timeout_s:g} s")
        if t >= self._next_request:
            self.hw.request_heartbeats()
            self._next_request = t + HEARTBEAT_REQUEST_S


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


class Running(Phase):
    """The control ticks: safety check -> control step -> torques on the bus; then the bookkeeping.

    The reference is a function of time alone, so the next tick's is sampled after
    the write (off the compute time); ``run_for`` [s] ends the phase (None: until a stop).
    """

    name = "RUNNING"

    def __init__(self, hw: OdriveAxes, monitor: SafetyMonitor, step: ControlStep, reference, stats, log,
                 period_s: float, run_for: float | None):
        self.hw, self.monitor, self.step, self.reference = hw, monitor, step, reference
        self.stats, self.log, self.period_s, self.run_for = stats, log, period_s, run_for
        self.result = None
        self.t = 0.0  # control time of the last tick [s]
        self._ahead = (0, reference.sample(0.0))

    def tick(self, tick: int, t: float, now: float) -> None:
        hw = self.hw
        self.monitor.check(hw.feedback, now)
        angles, speeds = hw.wheel_state()
        ahead, ref = self._ahead
        if ahead != tick:
            ref = self.reference.sample(t)
        self.result = result = self.step(t, angles, speeds, ref)
        hw.write(result.tau)

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        r, stats, log, period = self.result, self.stats, self.log, self.period_s
        self.t = r.t
        out, ref = r.output, r.reference
        stats.frames["torque_commands"] += 3
        stats.add_state(r.t, r.q, r.qdot, ref.q, r.tau)
        stats.add_timing(lateness_s * 1e6, compute_s * 1e6, missed)
        if log is not None:
            wall = time.time_ns()
            log.add(state_record(wall, r.t, r.q, r.qdot, ref.q, ref.qdot, r.tau, out.tau_ct, out.tau_lv, out.f, out.a))
            log.add(timing_record(wall, tick, lateness_s * 1e6, compute_s * 1e6, missed))
        self._ahead = (next_tick, self.reference.sample(next_tick * period))
        if self.run_for is not None and next_tick * period >= self.run_for - 1e-9:
            self.over = True
