"""Computed torque (8) and bounded velocity (22) controllers.

Pure functions of (q, qdot, reference): no clocks, buses or files, so the
offline simulator, the daemon and log replay call exactly this code. The
``update`` methods are the real-time path: plain float arithmetic, a few
tuples allocated, no blocking and no logging.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

from .model import RobotModel, Vec3
from .shaping import shaping
from .trajectories import Reference

if TYPE_CHECKING:
    from ..config.schema import ControllerConfig

ZERO: Vec3 = (0.0, 0.0, 0.0)


class ControlOutput(NamedTuple):
    """One controller update. Torques in N m per wheel (1, 2, 3)."""

    tau: Vec3  # the command: tau_CT (+ tau_LV for BV)
    tau_ct: Vec3  # eq. (8)
    tau_lv: Vec3  # eq. (19); zero for CT
    f: Vec3  # F(qdot) of eq. (10)-(11); zero for CT
    a: Vec3  # diagonal of A, eq. (20); zero for CT


@dataclass(frozen=True)
class ComputedTorque:
    """tau_CT = B^-1 [M (qddot_d - kD e_dot - kP e) + C qdot], eq. (8), + tau_f(thetadot).

    The model's wheel friction (zero unless [robot] gives it, as in the paper) is
    cancelled as the rest of eq. (1) is: with the model exact, the closed loop is
    still (9), and with tau_LV (23).
    """

    model: RobotModel
    kp: Vec3
    kd: Vec3

    name = "ct"

    @classmethod
    def from_config(cls, model: RobotModel, cfg: ControllerConfig) -> "ComputedTorque":
        kp, kd = cfg.gains
        return cls(model, kp, kd)

    def tracking_acceleration(self, q: Vec3, qdot: Vec3, ref: Reference) -> Vec3:
        """z = qddot_d - kD (qdot - qdot_d) - kP (q - q_d), eq. (21)."""
        kp, kd = self.kp, self.kd
        qd, vd, ad = ref.q, ref.qdot, ref.qddot
        return (
            ad[0] - kd[0] * (qdot[0] - vd[0]) - kp[0] * (q[0] - qd[0]),
            ad[1] - kd[1] * (qdot[1] - vd[1]) - kp[1] * (q[1] - qd[1]),
            ad[2] - kd[2] * (qdot[2] - vd[2]) - kp[2] * (q[2] - qd[2]),
        )

    def computed_torque(self, q: Vec3, qdot: Vec3, z: Vec3) -> Vec3:
        model = self.model
        mx, my, mp = model.inertia_diagonal
        cx, cy, cp = model.coriolis_force(qdot)
        tau = model.wheel_torques(q[2], (mx * z[0] + cx, my * z[1] + cy, mp * z[2] + cp))
        if model.friction.any:
            f = model.friction_torques(q[2], qdot)
            return (tau[0] + f[0], tau[1] + f[1], tau[2] + f[2])
        return tau

    def update(self, q: Vec3, qdot: Vec3, ref: Reference) -> ControlOutput:
        tau = self.computed_torque(q, qdot, self.tracking_acceleration(q, qdot, ref))
        return ControlOutput(tau, tau, ZERO, ZERO, ZERO)


@dataclass(frozen=True)
class BoundedVelocity(ComputedTorque):
    """tau_BV = tau_CT + tau_LV, eq. (22), with tau_LV = B^-1 M A F(qdot), eq. (19).

    a_i = lambda_i + |z_i| (20), z from (21); f_i is the corrected eq. (11).
    Bounds in m/s and rad/s, Delta in the same units, lambda in m/s^2, rad/s^2.
    """

    lower: Vec3 = ZERO
    upper: Vec3 = ZERO
    delta: Vec3 = ZERO
    lambda_: Vec3 = ZERO

    name = "bv"

    @classmethod
    def from_config(cls, model: RobotModel, cfg: ControllerConfig) -> "BoundedVelocity":
        kp, kd = cfg.gains
        return cls(model, kp, kd, cfg.lower_bounds, cfg.upper_bounds, cfg.delta, cfg.lambda_)

    def update(self, q: Vec3, qdot: Vec3, ref: Reference) -> ControlOutput:
        z = self.tracking_acceleration(q, qdot, ref)
        tau_ct = self.computed_torque(q, qdot, z)
        lo, hi, de, la = self.lower, self.upper, self.delta, self.lambda_
        f = (
            shaping(qdot[0], lo[0], hi[0], de[0]),
            shaping(qdot[1], lo[1], hi[1], de[1]),
            shaping(qdot[2], lo[2], hi[2], de[2]),
        )
        a = (la[0] + abs(z[0]), la[1] + abs(z[1]), la[2] + abs(z[2]))
        mx, my, mp = self.model.inertia_diagonal
        tau_lv = self.model.wheel_torques(q[2], (mx * a[0] * f[0], my * a[1] * f[1], mp * a[2] * f[2]))
        tau = (tau_ct[0] + tau_lv[0], tau_ct[1] + tau_lv[1], tau_ct[2] + tau_lv[2])
        return ControlOutput(tau, tau_ct, tau_lv, f, a)


def make_controller(kind: str, model: RobotModel, cfg: ControllerConfig) -> ComputedTorque:
    """'bv' -> :class:`BoundedVelocity`, 'ct' -> :class:`ComputedTorque`."""
    return {"bv": BoundedVelocity, "ct": ComputedTorque}[kind].from_config(model, cfg)
