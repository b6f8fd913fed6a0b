"""Wheel friction of the simulated robot: viscous and Coulomb, per wheel, at the wheel.

The paper's model (1) has no friction, and neither has the controller; a real
robot does, so the plant can have it ([plant] ``viscous_friction_nm_s_per_rad``
and ``coulomb_friction_nm``). Each wheel i loses

    tau_f,i = b_i thetadot_i + c_i sign(thetadot_i)   [N m]

of its motor torque, with thetadot_i its speed [rad/s], b_i [N m s/rad] and
c_i [N m] (sign(0) = 0: no stiction model). The robot then obeys eq. (1) with
tau - tau_f. Pure and real-time safe: floats and tuples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .model import RobotModel, Vec3

if TYPE_CHECKING:
    from ..config.schema import PlantOverrides

ZERO: Vec3 = (0.0, 0.0, 0.0)


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


@dataclass(frozen=True)
class WheelFriction:
    """b_i [N m s/rad] and c_i [N m] of wheels 1, 2, 3."""

    viscous_nm_s_per_rad: Vec3 = ZERO
    coulomb_nm: Vec3 = ZERO

    @classmethod
    def from_config(cls, plant: PlantOverrides) -> "WheelFriction":
        return cls(tuple(plant.viscous_friction_nm_s_per_rad), tuple(plant.coulomb_friction_nm))  # type: ignore[arg-type]

    @property
    def any(self) -> bool:
        return any(self.viscous_nm_s_per_rad) or any(self.coulomb_nm)

    def torques(self, wheel_speeds: Vec3) -> Vec3:
        """tau_f = b thetadot + c sign(thetadot) per wheel [N m]. Real-time safe."""
        b, c = self.viscous_nm_s_per_rad, self.coulomb_nm
        w0, w1, w2 = wheel_speeds
        return (b[0] * w0 + c[0] * _sign(w0), b[1] * w1 + c[1] * _sign(w1), b[2] * w2 + c[2] * _sign(w2))


@dataclass(frozen=True)
class FrictionPlant:
    """Eq. (1) with wheel friction: qddot = M^-1 (B (tau - tau_f(thetadot)) - C qdot).

    Offers what the integrators of :mod:`~omr_rt.control.integration` and the
    plants call on a :class:`RobotModel` (``forward_dynamics``, ``wheel_speeds``),
    so RK4 sees the friction at each of its stages.
    """

    model: RobotModel
    friction: WheelFriction

    def wheel_speeds(self, phi: float, qdot: Vec3) -> Vec3:
        return self.model.wheel_speeds(phi, qdot)

    def forward_dynamics(self, q: Vec3, qdot: Vec3, tau: Vec3) -> Vec3:
        """Real-time safe."""
        f = self.friction.torques(self.model.wheel_speeds(q[2], qdot))
        return self.model.forward_dynamics(q, qdot, (tau[0] - f[0], tau[1] - f[1], tau[2] - f[2]))


def plant_dynamics(model: RobotModel, friction: WheelFriction):
    """The model itself when there is no friction (nothing added to the step), else a FrictionPlant."""
    return FrictionPlant(model, friction) if friction.any else model
