"""The daemon's phases, each a :class:`~omr_rt.daemon.loop.Phase` of the one loop.

STARTING (every board's heartbeat) -> ARMING (Clear_Errors, torque mode,
closed loop; zero torque fed meanwhile so that the boards' watchdogs stay
quiet) -> FRESH (real time: zero torque until every estimate is younger than
the age limit) -> RUNNING (the control ticks, then the controlled stop). A
phase that cannot reach its goal in time raises
:class:`~omr_rt.errors.ControlFault`.
"""

from __future__ import annotations

import time

from ..control.step import ControlStep
from ..control.stopping import StopLimits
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
    """The control ticks, and the controlled stop that ends them.

    Per tick: safety check -> control step -> torques on the bus; then the bookkeeping. The
    reference is a function of time, so the next tick's is sampled after the write (off the
    compute time). A stop request (``requests()`` returns its reason: a signal, a logging
    failure) or the end of ``run_for`` [s] turns the reference into a deceleration to rest
    from the next tick on (:mod:`omr_rt.control.stopping`); the phase is over once the
    reference and the robot are at rest, or ``limits.timeout_s`` after the stop began
    (``stop_timed_out``). ``on_stop(reason)`` and ``event(level, name, detail)`` report.
    """

    name = "RUNNING"

    def __init__(self, hw: OdriveAxes, monitor: SafetyMonitor, step: ControlStep, reference, stats, log,
                 period_s: float, run_for: float | None, limits: StopLimits, requests, on_stop, event):
        self.hw, self.monitor, self.step, self.reference = hw, monitor, step, reference
        self.stats, self.log, self.period_s, self.run_for = stats, log, period_s, run_for
        self.limits, self.requests, self.on_stop, self.event = limits, requests, on_stop, event
        self.result = None
        self.t = 0.0  # control time of the last tick [s]
        self.sent = True  # the last tick's torques went out
        self.stop_reason: str | None = None
        self.stop_began: float | None = None  # control time [s]
        self.stop_timed_out = False
        self._stop_ends = 0.0  # when the deceleration reaches rest [s]
        self._failing = False  # sends were failing at the last tick
        self._ahead = (0, reference.sample(0.0))

    def tick(self, tick: int, t: float, now: float) -> None:
        hw = self.hw
        self.monitor.check(hw.feedback, now, hw.send_failing_for(), hw.last_send_error)
        angles, speeds = hw.wheel_state()
        ahead, ref = self._ahead
        if ahead != tick:
            ref = self.reference.sample(t)
        self.result = result = self.step(t, angles, speeds, ref)
        self.sent = hw.write(result.tau)

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        r, stats, log, period = self.result, self.stats, self.log, self.period_s
        self.t = r.t
        out, ref = r.output, r.reference
        stats.frames["torque_commands"] += 3 if self.sent else 0
        stats.add_state(r.t, r.q, r.qdot, ref.q, r.tau)
        stats.add_timing(lateness_s * 1e6, compute_s * 1e6, missed)
        if log is not None:
            wall = time.time_ns()
            log.add(state_record(wall, r.t, r.q, r.qdot, ref.q, ref.qdot, ref.qddot, r.tau, out.tau_ct, out.tau_lv,
                                 out.f, out.a))
            log.add(timing_record(wall, tick, lateness_s * 1e6, compute_s * 1e6, missed))
        self._report_sends()
        t_next = next_tick * period
        if self.stop_began is None:
            reason = self.requests()
            if reason is None and self.run_for is not None and t_next >= self.run_for - 1e-9:
                reason = "reference finished"
            if reason is not None:
                self._begin_stop(reason, t_next)
        elif t_next >= self._stop_ends and self.limits.at_rest(r.qdot):
            self.over = True
        elif r.t - self.stop_began > self.limits.timeout_s:
            self.over = self.stop_timed_out = True
        self._ahead = (next_tick, self.reference.sample(t_next))

    def _begin_stop(self, reason: str, t: float) -> None:
        deceleration = self.limits.deceleration_from(self.reference.sample(t), t)
        self.reference = deceleration
        self.stop_reason, self.stop_began = reason, t
        self._stop_ends = t + deceleration.duration_s
        self.on_stop(reason)

    def _report_sends(self) -> None:
        """A warning when sends start failing, a note when they work again (not every tick)."""
        failing = not self.sent
        if failing and not self._failing:
            self.event("warning", "send-errors", f"CAN send failed after retries: {self.hw.last_send_error}")
        elif not failing and self._failing:
            self.event("info", "sends-recovered", f"{self.hw.send_errors} failed send attempts so far")
        self._failing = failing
