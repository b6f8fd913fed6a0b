"""Online shaping of the reference: ruckig's time-optimal, jerk-limited generator, one update per tick.

:class:`Shaper` holds the reference state (q_d, qdot_d, qddot_d) and moves it
towards a target each tick: a velocity (ruckig's velocity interface: the
target is clamped into the interval first, since that interface does not
apply velocity limits) or a pose, with a velocity and acceleration to arrive
with (the position interface, which keeps every axis inside the interval).

Condition (14) of Proposition 2 is what makes the interval: every velocity
the shaper puts out lies in [lower + Delta, upper - Delta] per axis, passed
here as ``lower``/``upper``. A new target starts from the current state, so
q_d, qdot_d and qddot_d stay continuous. Only a state that does not come from
this shaper (an analytic trajectory's, at a switch) can carry an acceleration
that would take the velocity out before the jerk limit turns it round; there
the start acceleration is dropped on that axis
(:func:`safe_start_acceleration`).

``step`` costs about 0.3 us; a new target about 3-20 us once. Pure: no clock,
the caller steps it once per tick of ``period_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, RuckigError

from ..errors import TrajectoryError
from .model import Vec3
from .trajectories import Reference

ZERO: Vec3 = (0.0, 0.0, 0.0)


def safe_start_acceleration(velocity: float, acceleration: float, jerk: float, low: float, high: float) -> float:
    """The initial acceleration to brake from: ``acceleration``, or 0 where the velocity it would
    reach before the jerk limit turns it round (v + a |a| / 2 j) lies outside [low, high]."""
    peak = velocity + acceleration * abs(acceleration) / (2.0 * jerk)
    # a state on one of ruckig's own profiles lands on the interval's edge exactly: allow rounding
    return acceleration if low - 1e-9 <= peak <= high + 1e-9 else 0.0


@dataclass(frozen=True)
class ShapingLimits:
    """Per axis (x, y, phi; world frame): the velocity interval [m/s, m/s, rad/s] and the
    acceleration [m/s^2, m/s^2, rad/s^2] and jerk [m/s^3, m/s^3, rad/s^3] limits."""

    lower: Vec3
    upper: Vec3
    acceleration: Vec3
    jerk: Vec3

    def clamp(self, velocity: Vec3) -> Vec3:
        """``velocity`` limited into the interval, axis by axis."""
        return tuple(float(min(hi, max(lo, v))) for v, lo, hi in zip(velocity, self.lower, self.upper))  # type: ignore

    def contains(self, velocity: Vec3, tolerance: float = 1e-9) -> bool:
        return all(lo - tolerance <= v <= hi + tolerance for v, lo, hi in zip(velocity, self.lower, self.upper))


class Shaper:
    def __init__(self, period_s: float, start: Reference):
        self.period_s = period_s
        self._otg = Ruckig(3, period_s)
        self._in = InputParameter(3)
        self._out = OutputParameter(3)
        self._in.current_position = list(start.q)
        self._in.current_velocity = list(start.qdot)
        self._in.current_acceleration = list(start.qddot)
        self.state = start
        self.finished = True  # no target: the state stays as it is
        self.past_end_s = 0.0  # at the tick that reached the target: how far past the arrival [s]
        self._moving = False

    def _set_limits(self, limits: ShapingLimits) -> None:
        inp = self._in
        inp.max_velocity = list(limits.upper)
        inp.min_velocity = list(limits.lower)
        inp.max_acceleration = list(limits.acceleration)
        inp.max_jerk = list(limits.jerk)
        # start from an acceleration the jerk limit can turn round inside the interval
        inp.current_acceleration = [safe_start_acceleration(v, a, j, lo, hi) for v, a, j, lo, hi in
                                    zip(inp.current_velocity, inp.current_acceleration, limits.jerk,
                                        limits.lower, limits.upper)]

    def velocity(self, target: Vec3, limits: ShapingLimits) -> Vec3:
        """Move to ``target`` velocity (clamped into the interval; returned) and keep it."""
        clamped = limits.clamp(target)
        self._set_limits(limits)
        inp = self._in
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = list(clamped)
        inp.target_acceleration = [0.0, 0.0, 0.0]
        inp.minimum_duration = None
        self.finished, self._moving = False, True
        return clamped

    def goal(self, pose: Vec3, limits: ShapingLimits, velocity: Vec3 = ZERO, acceleration: Vec3 = ZERO,
             minimum_duration_s: float | None = None) -> None:
        """Move to ``pose`` and arrive with ``velocity`` and ``acceleration`` (which must lie inside
        the limits), taking at least ``minimum_duration_s``."""
        if not limits.contains(velocity):
            raise TrajectoryError(f"arrival velocity {velocity} is outside condition (14)'s interval")
        self._set_limits(limits)
        inp = self._in
        inp.control_interface = ControlInterface.Position
        inp.target_position = list(pose)
        inp.target_velocity = list(velocity)
        inp.target_acceleration = list(acceleration)
        inp.minimum_duration = minimum_duration_s
        self.finished, self._moving = False, True

    def step(self) -> Reference:
        """Advance one tick; ``finished`` once the target is reached."""
        if not self._moving:
            return self.state
        result = self._update()
        out = self._out
        self.state = Reference(tuple(out.new_position), tuple(out.new_velocity), tuple(out.new_acceleration))
        out.pass_to_input(self._in)
        if result == Result.Finished:
            self.finished = True
            self.past_end_s = max(0.0, out.time - out.trajectory.duration)  # the tick ends this far past it
            # at a velocity target ruckig goes on at it; at a pose the state has arrived (the caller
            # switches to what comes next where it arrives moving)
            self._moving = self._in.control_interface == ControlInterface.Velocity
        return self.state

    def _update(self):
        """ruckig's update; where it finds no profile from the present acceleration (above the limits,
        say), once more from the acceleration limited, then from none: a jump in qddot_d only."""
        inp = self._in
        for attempt in range(3):
            try:
                result = self._otg.update(inp, self._out)
            except RuckigError:
                result = Result.Error
            if result in (Result.Working, Result.Finished):
                return result
            if attempt == 0:
                inp.current_acceleration = [min(m, max(-m, a)) for a, m in
                                            zip(inp.current_acceleration, inp.max_acceleration)]
            else:
                inp.current_acceleration = [0.0, 0.0, 0.0]
        raise TrajectoryError(f"the reference shaper found no profile: {result.name}")

    def restart(self, state: Reference) -> None:
        """Continue from ``state`` (a switch from another source): no target until one is set."""
        inp = self._in
        inp.current_position, inp.current_velocity, inp.current_acceleration = \
            list(state.q), list(state.qdot), list(state.qddot)
        self.state, self.finished, self._moving = state, True, False
