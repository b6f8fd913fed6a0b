"""Fixed-step integrators of eq. (1), shared by the offline simulator and firmware-sim.

Explicit Euler is the paper's Simulink ode1; classical RK4 holds the torque
over the step. Pure: q and qdot in, q and qdot out.
"""

from __future__ import annotations

from .model import RobotModel, Vec3


def euler_step(plant: RobotModel, q: Vec3, qdot: Vec3, tau: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """One explicit Euler step of eq. (1): wheel torques ``tau`` [N m] held for ``dt`` [s]."""
    acc = plant.forward_dynamics(q, qdot, tau)
    return (
        (q[0] + dt * qdot[0], q[1] + dt * qdot[1], q[2] + dt * qdot[2]),
        (qdot[0] + dt * acc[0], qdot[1] + dt * acc[1], qdot[2] + dt * acc[2]),
    )


def _axpy(a: float, x: Vec3, y: Vec3) -> Vec3:
    return (y[0] + a * x[0], y[1] + a * x[1], y[2] + a * x[2])


def rk4_step(plant: RobotModel, q: Vec3, qdot: Vec3, tau: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """One classical Runge-Kutta step of eq. (1) with ``tau`` held constant."""
    k1v, k1q = plant.forward_dynamics(q, qdot, tau), qdot
    q2, v2 = _axpy(dt / 2, k1q, q), _axpy(dt / 2, k1v, qdot)
    k2v, k2q = plant.forward_dynamics(q2, v2, tau), v2
    q3, v3 = _axpy(dt / 2, k2q, q), _axpy(dt / 2, k2v, qdot)
    k3v, k3q = plant.forward_dynamics(q3, v3, tau), v3
    q4, v4 = _axpy(dt, k3q, q), _axpy(dt, k3v, qdot)
    k4v, k4q = plant.forward_dynamics(q4, v4, tau), v4
    s = dt / 6.0
    new_q = tuple(q[i] + s * (k1q[i] + 2 * k2q[i] + 2 * k3q[i] + k4q[i]) for i in range(3))
    new_v = tuple(qdot[i] + s * (k1v[i] + 2 * k2v[i] + 2 * k3v[i] + k4v[i]) for i in range(3))
    return new_q, new_v  # type: ignore[return-value]


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}
