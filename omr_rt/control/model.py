"""Dynamics and wheel kinematics of the three-wheeled OMR, eqs. (1)-(2).

Pure arithmetic on 3-tuples of floats: no numpy, no clocks, no I/O. Tiny
matrices are several times faster in plain floats than in numpy (see
``make bench``), and every call here may run inside the real-time loop: none
allocates more than a few tuples, blocks or logs.

Conventions: q = (x_w [m], y_w [m], phi_w [rad]) in the world frame; qdot in
m/s and rad/s; tau = wheel torques [N m] of wheels 1, 2, 3; thetadot = wheel
speeds [rad/s].

Wheel friction (:mod:`~omr_rt.control.friction`), zero unless configured (the
paper's model has none), takes its part of the torque:
M qddot + C qdot = B (tau - tau_f(thetadot)).

The input matrix (2) is B(phi) = blkdiag(Rot(phi), 1) B0 with B0 = B(0), whose
column i is (cos beta_i, sin beta_i, L) / r for the wheel's push direction
beta_i. The printed eq. (2) has four entries L/r in row 3; B is 3x3, so row 3
is (L/r, L/r, L/r). Hence the closed-form inverse
B(phi)^-1 = B0^-1 blkdiag(Rot(-phi), 1), with B0^-1 computed once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .friction import WheelFriction

if TYPE_CHECKING:  # the config layer sits above this one: types only
    from ..config.schema import RobotConfig

Vec3 = tuple[float, float, float]
AXES = ("x", "y", "phi")
Mat3 = tuple[Vec3, Vec3, Vec3]


def _inverse3(m: Mat3) -> Mat3:
    """Closed-form inverse of a 3x3 matrix (adjugate over determinant)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    co00, co01, co02 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co00 + b * co01 + c * co02
    if abs(det) < 1e-300:
        raise ZeroDivisionError("singular input matrix")
    inv = 1.0 / det
    return (
        (co00 * inv, (c * h - b * i) * inv, (b * f - c * e) * inv),
        (co01 * inv, (a * i - c * g) * inv, (c * d - a * f) * inv),
        (co02 * inv, (b * g - a * h) * inv, (a * e - b * d) * inv),
    )


def _matvec(m: Mat3, v: Vec3) -> Vec3:
    r0, r1, r2 = m
    x, y, z = v
    return (
        r0[0] * x + r0[1] * y + r0[2] * z,
        r1[0] * x + r1[1] * y + r1[2] * z,
        r2[0] * x + r2[1] * y + r2[2] * z,
    )


def _matTvec(m: Mat3, v: Vec3) -> Vec3:
    (a, b, c), (d, e, f), (g, h, i) = m
    x, y, z = v
    return (a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z)


def rotate(phi: float, v: Vec3) -> Vec3:
    """blkdiag(Rot(phi), 1) v."""
    c, s = math.cos(phi), math.sin(phi)
    x, y, z = v
    return (c * x - s * y, s * x + c * y, z)


@dataclass(frozen=True)
class RobotModel:
    """Eqs. (1)-(2) for one set of Table 1 parameters.

    Build with :meth:`from_config`; all methods are pure and real-time safe.
    """

    mass_kg: float
    wheel_inertia_kg_m2: float
    body_inertia_kg_m2: float
    wheel_radius_m: float
    wheel_distance_m: float
    input_matrix_body: Mat3  # B0 = B(0)
    input_matrix_body_inverse: Mat3  # B0^-1
    inertia_diagonal: Vec3  # diagonal of M, eq. (2)
    coriolis_coefficient: float  # 3 J / (2 r^2), eq. (2)
    friction: WheelFriction = WheelFriction()

    @classmethod
    def from_config(cls, robot: RobotConfig) -> "RobotModel":
        r, L, J = robot.wheel_radius_m, robot.wheel_distance_m, robot.wheel_inertia_kg_m2
        betas = [math.radians(a) for a in robot.wheel_angles_deg]
        b0: Mat3 = (
            tuple(math.cos(b) / r for b in betas),
            tuple(math.sin(b) / r for b in betas),
            (L / r, L / r, L / r),
        )  # type: ignore[assignment]
        translational = robot.mass_kg + 3.0 * J / (2.0 * r * r)
        rotational = robot.body_inertia_kg_m2 + 3.0 * J * L * L / (r * r)
        return cls(
            mass_kg=robot.mass_kg,
            wheel_inertia_kg_m2=J,
            body_inertia_kg_m2=robot.body_inertia_kg_m2,
            wheel_radius_m=r,
            wheel_distance_m=L,
            input_matrix_body=b0,
            input_matrix_body_inverse=_inverse3(b0),
            inertia_diagonal=(translational, translational, rotational),
            coriolis_coefficient=3.0 * J / (2.0 * r * r),
            friction=WheelFriction(tuple(robot.viscous_friction_nm_s_per_rad),  # type: ignore[arg-type]
                                   tuple(robot.coulomb_friction_nm)),
        )

    # -- matrices of eq. (2), for tests, plots and the numpy reference ---------

    def inertia_matrix(self) -> Mat3:
        """M of eq. (2) [kg, kg m^2]; constant and diagonal."""
        mx, my, mp = self.inertia_diagonal
        return ((mx, 0.0, 0.0), (0.0, my, 0.0), (0.0, 0.0, mp))

    def coriolis_matrix(self, qdot: Vec3) -> Mat3:
        """C(q, qdot) of eq. (2)."""
        k = self.coriolis_coefficient * qdot[2]
        return ((0.0, k, 0.0), (-k, 0.0, 0.0), (0.0, 0.0, 0.0))

    def input_matrix(self, phi: float) -> Mat3:
        """B(phi) of eq. (2) [1/m]: rows x, y, phi; columns wheels 1-3."""
        c0, c1, c2 = zip(*self.input_matrix_body)
        cols = (rotate(phi, c0), rotate(phi, c1), rotate(phi, c2))
        return tuple(zip(*cols))  # type: ignore[return-value]

    def input_matrix_inverse(self, phi: float) -> Mat3:
        """B(phi)^-1 in closed form: B0^-1 blkdiag(Rot(-phi), 1)."""
        c, s = math.cos(phi), math.sin(phi)
        rot_t = ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))
        rows = self.input_matrix_body_inverse
        return tuple(_matTvec(rot_t, row) for row in rows)  # type: ignore[return-value]

    # -- real-time path ------------------------------------------------------

    def coriolis_force(self, qdot: Vec3) -> Vec3:
        """C(q, qdot) qdot [N, N m]. Real-time safe."""
        k = self.coriolis_coefficient * qdot[2]
        return (k * qdot[1], -k * qdot[0], 0.0)

    def generalized_force(self, phi: float, tau: Vec3) -> Vec3:
        """B(phi) tau [N, N, N m] from wheel torques tau [N m]. Real-time safe."""
        return rotate(phi, _matvec(self.input_matrix_body, tau))

    def wheel_torques(self, phi: float, force: Vec3) -> Vec3:
        """B(phi)^-1 force: the wheel torques [N m] that produce ``force``. Real-time safe."""
        return _matvec(self.input_matrix_body_inverse, rotate(-phi, force))

    def friction_torques(self, phi: float, qdot: Vec3) -> Vec3:
        """tau_f(thetadot) [N m] at the wheels' speeds B(phi)^T qdot. Real-time safe."""
        return self.friction.torques(self.wheel_speeds(phi, qdot))

    def forward_dynamics(self, q: Vec3, qdot: Vec3, tau: Vec3) -> Vec3:
        """qddot = M^-1 (B (tau - tau_f) - C qdot), from eq. (1). Real-time safe."""
        if self.friction.any:
            f = self.friction_torques(q[2], qdot)
            tau = (tau[0] - f[0], tau[1] - f[1], tau[2] - f[2])
        fx, fy, fp = self.generalized_force(q[2], tau)
        k = self.coriolis_coefficient * qdot[2]
        mx, my, mp = self.inertia_diagonal
        return ((fx - k * qdot[1]) / mx, (fy + k * qdot[0]) / my, fp / mp)

    def wheel_speeds(self, phi: float, qdot: Vec3) -> Vec3:
        """thetadot = B(phi)^T qdot [rad/s]: the rolling constraint. Real-time safe."""
        return _matTvec(self.input_matrix_body, rotate(-phi, qdot))

    def body_velocity(self, phi: float, wheel_speeds: Vec3) -> Vec3:
        """qdot = B(phi)^-T thetadot [m/s, m/s, rad/s]: the daemon's estimator. Real-time safe."""
        return rotate(phi, _matTvec(self.input_matrix_body_inverse, wheel_speeds))

    def body_frame_velocity(self, wheel_speeds: Vec3) -> Vec3:
        """B(0)^-T thetadot: the velocity in the robot's own frame; ``rotate(phi, .)`` of it is
        :meth:`body_velocity`, and its heading rate does not depend on phi. Real-time safe."""
        return _matTvec(self.input_matrix_body_inverse, wheel_speeds)
