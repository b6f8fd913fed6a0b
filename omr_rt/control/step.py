"""One control step: wheel state -> body state -> controller -> limited torques.

The daemon's tick and replay's re-run call this same object, so a recorded run
re-runs through exactly the code that commanded it. Pure and real-time safe:
floats and tuples, no clocks, no I/O.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..errors import ControlFault
from .controllers import ComputedTorque, ControlOutput
from .estimation import WheelOdometry
from .model import Vec3
from .trajectories import Reference


class StepResult(NamedTuple):
    t: float  # control time [s]
    q: Vec3  # estimated pose [m, m, rad]
    qdot: Vec3  # estimated velocity [m/s, m/s, rad/s]
    reference: Reference
    tau: Vec3  # the command: wheel torques [N m], limited
    output: ControlOutput  # the controller's terms before the limit


def clamp(torques: Vec3, limit_nm: float) -> Vec3:
    """Each wheel torque limited to [-limit_nm, limit_nm], keeping its sign."""
    t0, t1, t2 = torques
    lo = -limit_nm
    return (lo if t0 < lo else limit_nm if t0 > limit_nm else t0,
            lo if t1 < lo else limit_nm if t1 > limit_nm else t1,
            lo if t2 < lo else limit_nm if t2 > limit_nm else t2)


class ControlStep:
    """Odometry (wheel kinematics), the controller's ``update`` and the torque limit.

    Raises :class:`~omr_rt.errors.ControlFault` when the state or the command is
    not finite: a NaN must never reach the wheels.
    """

    def __init__(self, odometry: WheelOdometry, controller: ComputedTorque, torque_limit_nm: float):
        self.odometry = odometry
        self.controller = controller
        self.torque_limit_nm = torque_limit_nm

    def __call__(self, t: float, wheel_angles: Vec3, wheel_speeds: Vec3, reference: Reference) -> StepResult:
        if not math.isfinite(wheel_angles[0] + wheel_angles[1] + wheel_angles[2] + wheel_speeds[0] + wheel_speeds[1]
                             + wheel_speeds[2]):
            raise ControlFault(f"NaN or infinity in state or command at t = {t:.3f} s")
        q, qdot = self.odometry.update(wheel_angles, wheel_speeds)
        out = self.controller.update(q, qdot, reference)
        tau = clamp(out.tau, self.torque_limit_nm)
        # a NaN or an infinity anywhere makes the sum non-finite (finite values overflow it only
        # beyond 1e307, which is a fault as well)
        if not math.isfinite(q[0] + q[1] + q[2] + qdot[0] + qdot[1] + qdot[2] + out.tau[0] + out.tau[1]
                             + out.tau[2]):
            raise ControlFault(f"NaN or infinity in state or command at t = {t:.3f} s")
        return StepResult(t, q, qdot, reference, tau, out)
