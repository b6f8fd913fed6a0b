"""The armed daemon's control ticks (RUNNING, STOPPING) and the disarmed wait (DISARMED, FAULT).

:class:`Running` ticks: safety check -> control step -> torques on the bus
(the timed part); then, after the write, the bookkeeping, the commands the
command server handed over, and the next tick's reference from the
:class:`~omr_rt.control.motion.Motion` (a function of time and of commands,
sampled one tick ahead). A controlled stop (a signal, the end of the
reference, a logging failure, ``disarm``) turns the motion into a stop to
rest; the phase is over once the reference is held and every |qdot| is below
``rest_velocity``, or ``stop_timeout_s`` after the stop began
(``stop_timed_out``). ``estop`` raises a FAULT (an immediate stop with Estop).

:class:`Idle` ticks while disarmed or while a FAULT is latched: no torque,
odometry kept up to date, ``arm``, ``clear-fault`` and ``estop`` taken.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..commands.protocol import Command, Status
from ..control.motion import Motion
from ..control.step import ControlStep
from ..errors import ControlFault, TrajectoryError
from ..logs.layout import command_record, state_record, timing_record
from .hardware import OdriveAxes
from .loop import Phase
from ..commands.references import References
from .safety import SafetyMonitor
from .tuning import retune

ZERO = (0.0, 0.0, 0.0)


@dataclass
class Crew:
    """What a phase works with, the daemon's: the component, the math, the books, the outside."""

    hw: OdriveAxes
    step: ControlStep
    monitor: SafetyMonitor
    references: References
    stats: object  # RunStats
    log: object  # LogClient or None
    link: object  # CommandLink or None
    event: object  # (level, name, detail) -> None
    transition: object  # (state, detail) -> None
    t0_wall: float  # the daemon's start, for the log's t [s]

    def commands(self) -> list[Command]:
        """The commands handed over since the last call; their log entries to the logger."""
        link = self.link
        if link is None:
            return []
        commands = link.poll()
        if link.log_entries:
            if self.log is not None:
                t = time.time() - self.t0_wall
                for entry in link.log_entries:
                    self.log.add(command_record(t, entry))
            link.log_entries.clear()
        return commands


class Running(Phase):
    name = "RUNNING"

    def __init__(self, crew: Crew, motion: Motion, period_s: float, run_for: float | None, at_end_stop: bool,
                 timeout_s: float, rest_velocity, stop_timeout_s: float, requests):
        self.crew, self.motion, self.period_s = crew, motion, period_s
        self.run_for, self.at_end_stop, self.timeout_s = run_for, at_end_stop, timeout_s
        self.rest_velocity, self.stop_timeout_s, self.requests = rest_velocity, stop_timeout_s, requests
        self.result = None
        self.t = 0.0  # control time of the last tick [s]
        self.sent = True  # the last tick's torques went out
        self.stop_reason: str | None = None
        self.stop_began: float | None = None  # control time [s]
        self.stop_timed_out = False
        self.estop = False  # the fault is an estop command: Estop frames go out with the stop
        self._failing = False  # sends were failing at the last tick
        self._ahead = (0, motion.sample(0.0))

    def tick(self, tick: int, t: float, now: float) -> None:
        hw = self.crew.hw
        self.crew.monitor.check(hw.feedback, now, hw.send_failing_for(), hw.last_send_error)
        angles, speeds = hw.wheel_state()
        ahead, ref = self._ahead
        if ahead != tick:
            ref = self.motion.sample(t)
        self.result = result = self.crew.step(t, angles, speeds, ref)
        self.sent = hw.write(result.tau)

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        r, crew, period = self.result, self.crew, self.period_s
        self.t = r.t
        out, ref = r.output, r.reference
        crew.stats.frames["torque_commands"] += 3 if self.sent else 0
        crew.stats.add_state(r.t, r.q, r.qdot, ref.q, r.tau)
        crew.stats.add_timing(lateness_s * 1e6, compute_s * 1e6, missed)
        age_us = crew.hw.data_age() * 1e6
        crew.stats.add_data_age(age_us)
        if crew.log is not None:
            wall = time.time_ns()
            crew.log.add(state_record(wall, r.t, r.q, r.qdot, ref.q, ref.qdot, ref.qddot, r.tau, out.tau_ct,
                                      out.tau_lv, out.f, out.a))
            crew.log.add(timing_record(wall, tick, lateness_s * 1e6, compute_s * 1e6, missed, age_us))
        self._report_sends()
        t_next = next_tick * period
        for command in crew.commands():
            self._apply(command, t_next)
        if self.stop_began is None:
            reason = self.requests()
            if reason is None and self.run_for is not None and t_next >= self.run_for - 1e-9:
                reason = "reference finished"
            if reason is None and self.at_end_stop and self.motion.trajectory_done:
                reason = "reference finished"
            if reason is not None:
                self.begin_stop(reason, t_next)
        elif self.motion.at_rest and self._at_rest(r.qdot):
            self.over = True
        elif r.t - self.stop_began > self.stop_timeout_s:
            self.over = self.stop_timed_out = True
        self._ahead = (next_tick, self.motion.sample(t_next))

    def _at_rest(self, qdot) -> bool:
        rest = self.rest_velocity
        return abs(qdot[0]) < rest[0] and abs(qdot[1]) < rest[1] and abs(qdot[2]) < rest[2]

    def begin_stop(self, reason: str, t: float) -> None:
        """The reference stops to rest from tick time ``t`` [s] on."""
        self.motion.stop()
        self.stop_reason, self.stop_began = reason, t
        self.crew.transition("STOPPING", reason)

    def _apply(self, command: Command, t_next: float) -> None:
        """A command the server accepted, from the next tick (at ``t_next``) on; what the loop cannot do
        now is an event."""
        motion, kind = self.motion, command.kind
        if self.stop_began is not None and kind != "estop":
            self.crew.event("warning", "command-refused", f"{kind}: the robot is stopping ({self.stop_reason})")
            return
        if kind == "estop":
            self.estop = True
            raise ControlFault("estop requested")
        if kind == "disarm":
            self.begin_stop("disarm", t_next)
        elif kind == "velocity":
            motion.velocity(command.values, self.timeout_s, body_frame=command.flag)
        elif kind == "goal":
            motion.goal(command.values, relative=command.flag)
        elif kind == "path":
            motion.path(command.waypoints, command.flag)
        elif kind == "trajectory":  # (14) was checked by the server for this placement's heading
            try:
                references = self.crew.references
                references.follow(motion, references.names[int(command.values[0])], command.values[1])
            except TrajectoryError as exc:
                self.crew.event("warning", "command-refused", str(exc))
        elif kind == "set-parameter":
            retune(self.crew, command, motion)
        elif kind == "stop":
            motion.stop()
        elif kind == "hold":
            motion.hold()
        elif kind == "set-pose":
            if motion.at_rest:
                odometry = self.crew.step.odometry
                motion.reframe(odometry.pose, command.values)
                odometry.pose = tuple(command.values)
            else:
                self.crew.event("warning", "command-refused", "set-pose: only while holding at rest")

    def _report_sends(self) -> None:
        """A warning when sends start failing, a note when they work again (not every tick)."""
        failing = not self.sent
        if failing and not self._failing:
            self.crew.event("warning", "send-errors", f"CAN send failed after retries: {self.crew.hw.last_send_error}")
        elif not failing and self._failing:
            self.crew.event("info", "sends-recovered", f"{self.crew.hw.send_errors} failed send attempts so far")
        self._failing = failing

    def status(self, state: str) -> Status:
        r, m = self.result, self.motion
        if r is None:
            return Status(state, m.source, m.target, m.state.q, ZERO, m.state.q, ZERO, 0.0, 0, 0, 0, None)
        stats = self.crew.stats
        shown = "HOLD" if state == "RUNNING" and m.source == "hold" else state
        return Status(shown, m.source, m.target, r.q, r.qdot, r.reference.q, r.reference.qdot, r.t, stats.ticks,
                      stats.deadline_misses, self.crew.hw.send_errors, None)


class Idle(Phase):
    """Disarmed (``latched`` False) or a FAULT latched: no torque; over on ``arm`` (``arm`` True)."""

    name = "IDLE"

    def __init__(self, crew: Crew, latched_fault: str | None):
        self.crew = crew
        self.fault = latched_fault
        self.arm = False

    def tick(self, tick: int, t: float, now: float) -> None:
        self.crew.step.odometry.update(*self.crew.hw.wheel_state())  # the robot may be pushed meanwhile

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        crew = self.crew
        for command in crew.commands():
            if command.kind == "estop":
                unsent = crew.hw.safe_stop(1.0, estop=True)
                self.fault = "estop requested" + (f" (Estop not confirmed on nodes {unsent})" if unsent else "")
                crew.transition("FAULT", self.fault)
            elif command.kind == "clear-fault" and self.fault is not None:
                crew.event("info", "fault-cleared", self.fault)
                self.fault = None
                crew.transition("DISARMED", "fault cleared")
            elif command.kind == "set-parameter":
                retune(crew, command)
            elif command.kind == "arm" and self.fault is None:
                self.arm = self.over = True

    def status(self) -> Status:
        return resting_status(self.crew, "FAULT" if self.fault else "DISARMED", self.fault)


def resting_status(crew: Crew, state: str, fault: str | None = None) -> Status:
    """The state while nothing is controlled: the odometry's pose, no reference."""
    odometry = crew.step.odometry
    return Status(state, "none", None, odometry.pose, odometry.velocity, odometry.pose, ZERO, 0.0, crew.stats.ticks,
                  crew.stats.deadline_misses, crew.hw.send_errors if crew.hw else 0, fault)
