"""Wheel friction: viscous and Coulomb, per wheel, at the wheel.

The paper's model (1) has no friction; a real robot has, so the model may:
[robot] ``viscous_friction_nm_s_per_rad`` and ``coulomb_friction_nm`` (zero by
default: the paper's model), [plant] overriding them for the simulated robot.
Each wheel i loses

    tau_f,i = b_i thetadot_i + c_i sign(thetadot_i)   [N m]

of its torque, with thetadot_i its speed [rad/s], b_i [N m s/rad] and c_i [N m]
(sign(0) = 0: no stiction model), so eq. (1) reads
M qddot + C qdot = B (tau - tau_f). Pure and real-time safe: floats and tuples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


@dataclass(frozen=True)
class WheelFriction:
    """b_i [N m s/rad] and c_i [N m] of wheels 1, 2, 3."""

    viscous_nm_s_per_rad: Vec3 = ZERO
    coulomb_nm: Vec3 = ZERO
    any: bool = field(init=False, compare=False)  # some wheel has some: computed once, read per step

    def __post_init__(self) -> None:
        object.__setattr__(self, "any", any(self.viscous_nm_s_per_rad) or any(self.coulomb_nm))

    def torques(self, wheel_speeds: Vec3) -> Vec3:
        """tau_f = b thetadot + c sign(thetadot) per wheel [N m]. Real-time safe."""
        b, c = self.viscous_nm_s_per_rad, self.coulomb_nm
        w0, w1, w2 = wheel_speeds
        return (b[0] * w0 + c[0] * _sign(w0), b[1] * w1 + c[1] * _sign(w1), b[2] * w2 + c[2] * _sign(w2))
