"""A controlled stop: the reference decelerates from its current state to rest, then holds.

Jerk-limited, each axis within its deceleration, computed once by ruckig's
velocity interface (target velocity and acceleration zero; the position is
free) and then sampled. The velocity starts inside condition (14)'s interval
[lower + Delta, upper - Delta] and falls to 0, which lies inside it too; the
only way out would be an initial acceleration that carries the velocity on
while the jerk limit turns it round (by a |a| / (2 j) on that axis), so on
an axis where that would leave the interval the stop starts from zero
acceleration instead. ``sample`` is real-time safe (about 0.4 us).
"""

from __future__ import annotations

from dataclasses import dataclass

from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from ..errors import TrajectoryError
from .model import Vec3
from .trajectories import Reference


def safe_start_acceleration(velocity: float, acceleration: float, jerk: float, low: float, high: float) -> float:
    """The initial acceleration to brake from: ``acceleration``, or 0 where the velocity it would
    reach before the jerk limit turns it round (v + a |a| / 2 j) lies outside [low, high]."""
    peak = velocity + acceleration * abs(acceleration) / (2.0 * jerk)
    return acceleration if low <= peak <= high else 0.0


class Deceleration:
    """Rest from ``start`` (a reference sampled at ``t0`` [s]) within ``max_deceleration`` [m/s^2,
    m/s^2, rad/s^2] and ``max_jerk`` [m/s^3, m/s^3, rad/s^3]; ``lower``/``upper`` are the velocity
    interval the reference must keep (condition (14): the bounds shrunk by Delta)."""

    def __init__(self, start: Reference, t0: float, max_deceleration: Vec3, max_jerk: Vec3, lower: Vec3,
                 upper: Vec3):
        self.t0 = t0
        accelerations = [safe_start_acceleration(v, a, j, lo, hi) for v, a, j, lo, hi in
                         zip(start.qdot, start.qddot, max_jerk, lower, upper)]
        inp = InputParameter(3)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = list(start.q)
        inp.current_velocity = list(start.qdot)
        inp.current_acceleration = accelerations
        inp.target_velocity = [0.0, 0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        inp.max_velocity = [max(abs(lo), abs(hi)) for lo, hi in zip(lower, upper)]  # not applied by this interface
        inp.max_acceleration = list(max_deceleration)
        inp.max_jerk = list(max_jerk)
        self.trajectory = Trajectory(3)
        result = Ruckig(3).calculate(inp, self.trajectory)
        if result not in (Result.Working, Result.Finished):
            raise TrajectoryError(f"no deceleration profile from qdot_d = {start.qdot} ({result.name})")
        self.duration_s = self.trajectory.duration

    def sample(self, t: float) -> Reference:
        position, velocity, acceleration = self.trajectory.at_time(t - self.t0 if t > self.t0 else 0.0)
        return Reference(tuple(position), tuple(velocity), tuple(acceleration))


@dataclass(frozen=True)
class StopLimits:
    """How a controlled stop goes: deceleration [m/s^2, m/s^2, rad/s^2] and jerk [m/s^3, m/s^3,
    rad/s^3] limits, the velocity interval of condition (14), and when it is over: every |qdot|
    below ``rest_velocity`` [m/s, m/s, rad/s] once the reference is at rest, or ``timeout_s`` [s]."""

    deceleration: Vec3
    jerk: Vec3
    lower: Vec3
    upper: Vec3
    rest_velocity: Vec3
    timeout_s: float

    def deceleration_from(self, start: Reference, t0: float) -> Deceleration:
        return Deceleration(start, t0, self.deceleration, self.jerk, self.lower, self.upper)

    def at_rest(self, qdot: Vec3) -> bool:
        r = self.rest_velocity
        return abs(qdot[0]) < r[0] and abs(qdot[1]) < r[1] and abs(qdot[2]) < r[2]
