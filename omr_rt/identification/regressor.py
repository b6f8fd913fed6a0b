"""Eq. (1) with wheel friction, linear in the parameters, over the intervals between encoder samples.

Over an interval k of length dt_k, from a sample (q_k, qdot_k, thetadot_k) to
the next, with the wheel torques' impulse u_k = integral of tau dt (the torques
are held between frames), eq. (1) integrated by explicit Euler reads

    M Delta qdot_k + dt_k C(qdot_k) qdot_k = B(phi_k) (u_k - dt_k tau_f(thetadot_k))

(the same step as the simulated plants take, and the impulse-momentum form of
the continuous eq. (1) to first order in dt). With eq. (2),
M = diag(m + k, m + k, I_z + 2 L^2 k), k = 3 J / (2 r^2) and
C qdot = k phidot (ydot, -xdot, 0), so for wheel i, with Bi = B(phi_k)^-1:

    u_ik = m [Bi (Delta xdot, Delta ydot, 0)]_i + I_z [Bi (0, 0, Delta phidot)]_i
         + J 3/(2 r^2) [Bi (Delta xdot + dt phidot ydot, Delta ydot - dt phidot xdot, 2 L^2 Delta phidot)]_i
         + b_i dt thetadot_i + c_i dt sign(thetadot_i) + delta (tau_i(end) - tau_i(start))

linear in theta = (m, I_z, J, b_1..3, c_1..3, delta). J is told apart from m
only by the C term (phidot times the speed), I_z from J only through it too.
The last column is a delay delta [s] between a torque frame's stamp and its
effect: tau(t - delta) ~ tau(t) - delta tau'(t), first order (the torques are
smooth at the ms scale); in lockstep it is 0 by construction and comes out so.

Pure: numpy arrays in, arrays out. Units: m, rad, s, N m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the parameter vector, in the regressor's column order: name, wheel (None: one for the robot), unit
PARAMETERS = (
    ("mass_kg", None, "kg"),
    ("body_inertia_kg_m2", None, "kg m^2"),
    ("wheel_inertia_kg_m2", None, "kg m^2"),
    *(("viscous_friction_nm_s_per_rad", w, "N m s/rad") for w in range(3)),
    *(("coulomb_friction_nm", w, "N m") for w in range(3)),
    ("torque_delay_s", None, "s"),
)
MASS, BODY_INERTIA, WHEEL_INERTIA = 0, 1, 2
VISCOUS, COULOMB = slice(3, 6), slice(6, 9)
DELAY = 9


def parameter_label(index: int) -> str:
    name, wheel, _ = PARAMETERS[index]
    return name if wheel is None else f"{name} of wheel {wheel + 1}"


@dataclass(frozen=True)
class Geometry:
    """The part of Table 1 the fit takes as known: r [m], L [m] and B0 = B(0) of eq. (2) [1/m]."""

    wheel_radius_m: float
    wheel_distance_m: float
    input_matrix_body: np.ndarray  # B0, rows x, y, phi; columns wheels

    @classmethod
    def from_model(cls, model) -> "Geometry":
        """From a :class:`~omr_rt.control.model.RobotModel` (its geometry only)."""
        return cls(model.wheel_radius_m, model.wheel_distance_m, np.array(model.input_matrix_body))

    @property
    def inverse_body(self) -> np.ndarray:
        return np.linalg.inv(self.input_matrix_body)


def rotate(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """blkdiag(Rot(phi), 1) v, row by row: phi (N,), v (N, 3)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def body_velocity(geometry: Geometry, phi: np.ndarray, wheel_speeds: np.ndarray) -> np.ndarray:
    """qdot = B(phi)^-T thetadot (N, 3): the daemon's estimator, row by row."""
    return rotate(phi, wheel_speeds @ geometry.inverse_body)  # (B0^-T w)^T = w^T B0^-1


def heading_change(geometry: Geometry, wheel_angle_change: np.ndarray) -> np.ndarray:
    """Delta phi = (B0^-T Delta theta)_phi (N,): the heading from wheel angles alone (it does not
    depend on the path, so odometry's heading is this sum)."""
    return wheel_angle_change @ geometry.inverse_body[:, 2]


def interval_rows(geometry: Geometry, phi: np.ndarray, qdot: np.ndarray, qdot_next: np.ndarray,
                  wheel_speeds: np.ndarray, dt: np.ndarray, torque_change: np.ndarray) -> np.ndarray:
    """The regressor of every interval: (N, 3 wheels, 10 parameters).

    phi (N,) [rad], qdot and qdot_next (N, 3) world velocities at the interval's start and end,
    wheel_speeds (N, 3) [rad/s] at its start, dt (N,) [s], torque_change (N, 3) [N m]: the held
    torque at the end minus at the start (the delay column).
    """
    n = len(dt)
    inv_body = geometry.inverse_body
    r, L = geometry.wheel_radius_m, geometry.wheel_distance_m
    k_unit = 3.0 / (2.0 * r * r)  # k / J of eq. (2)
    dv = qdot_next - qdot
    zero = np.zeros(n)

    def to_wheels(force: np.ndarray) -> np.ndarray:  # B(phi)^-1 f = B0^-1 Rot(-phi) f, row by row
        return rotate(-phi, force) @ inv_body.T

    rows = np.zeros((n, 3, len(PARAMETERS)))
    rows[:, :, MASS] = to_wheels(np.stack([dv[:, 0], dv[:, 1], zero], axis=1))
    rows[:, :, BODY_INERTIA] = to_wheels(np.stack([zero, zero, dv[:, 2]], axis=1))
    coriolis_dt = dt * qdot[:, 2]
    rows[:, :, WHEEL_INERTIA] = k_unit * to_wheels(np.stack(
        [dv[:, 0] + coriolis_dt * qdot[:, 1], dv[:, 1] - coriolis_dt * qdot[:, 0], 2.0 * L * L * dv[:, 2]], axis=1))
    for wheel in range(3):
        rows[:, wheel, VISCOUS.start + wheel] = dt * wheel_speeds[:, wheel]
        rows[:, wheel, COULOMB.start + wheel] = dt * np.sign(wheel_speeds[:, wheel])
    rows[:, :, DELAY] = torque_change
    return rows


def torque_impulse(times: np.ndarray, torques: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """integral of tau dt over [start, end] for a torque held from each of ``times`` to the next
    (zero before the first) [N m s]; times sorted, shape (F,); starts and ends (N,)."""
    if len(times) == 0:
        return np.zeros(len(starts))
    # the running integral at each switch, then linear in between
    held = np.diff(times) * torques[:-1]
    knots = np.concatenate([[0.0], np.cumsum(held)])

    def running(t):
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        value = knots[i] + torques[i] * (t - times[i])
        return np.where(t < times[0], 0.0, value)

    return running(ends) - running(starts)


def held_torque(times: np.ndarray, torques: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The torque in force at each of ``at`` (zero before the first frame)."""
    if len(times) == 0:
        return np.zeros(len(at))
    i = np.searchsorted(times, at, side="right") - 1
    return np.where(i < 0, 0.0, torques[np.clip(i, 0, len(times) - 1)])
