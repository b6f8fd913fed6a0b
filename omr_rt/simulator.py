"""Offline closed-loop simulation: controller + plant dynamics, fixed step.

The plant is :class:`~omr_rt.model.RobotModel` with the config's [plant]
parameters (which may differ from the controller's nominal [robot] ones).
Explicit Euler at dt (the paper's Simulink ode1 at 1 ms) or classical RK4 with
the torque held over the step. Pure: no clocks, no files.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import Config
from .controllers import make_controller
from .model import RobotModel, Vec3
from .record import RecordBuilder, RunRecord
from .trajectories import check_condition_14, make_trajectory


def euler_step(plant: RobotModel, q: Vec3, qdot: Vec3, tau: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """One explicit Euler step of eq. (1)."""
    acc = plant.forward_dynamics(q, qdot, tau)
    return (
        (q[0] + dt * qdot[0], q[1] + dt * qdot[1], q[2] + dt * qdot[2]),
        (qdot[0] + dt * acc[0], qdot[1] + dt * acc[1], qdot[2] + dt * acc[2]),
    )


def rk4_step(plant: RobotModel, q: Vec3, qdot: Vec3, tau: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """One classical Runge-Kutta step of eq. (1) with tau held constant."""

    def axpy(a, x, y):
        return (y[0] + a * x[0], y[1] + a * x[1], y[2] + a * x[2])

    k1v = plant.forward_dynamics(q, qdot, tau)
    k1q = qdot
    q2, v2 = axpy(dt / 2, k1q, q), axpy(dt / 2, k1v, qdot)
    k2v, k2q = plant.forward_dynamics(q2, v2, tau), v2
    q3, v3 = axpy(dt / 2, k2q, q), axpy(dt / 2, k2v, qdot)
    k3v, k3q = plant.forward_dynamics(q3, v3, tau), v3
    q4, v4 = axpy(dt, k3q, q), axpy(dt, k3v, qdot)
    k4v, k4q = plant.forward_dynamics(q4, v4, tau), v4
    s = dt / 6.0
    new_q = tuple(q[i] + s * (k1q[i] + 2 * k2q[i] + 2 * k3q[i] + k4q[i]) for i in range(3))
    new_v = tuple(qdot[i] + s * (k1v[i] + 2 * k2v[i] + 2 * k3v[i] + k4v[i]) for i in range(3))
    return new_q, new_v  # type: ignore[return-value]


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}


@dataclass(frozen=True)
class SimulationSetup:
    controller: str
    trajectory: str
    duration_s: float
    dt_s: float
    integrator: str


def setup_from(config: Config, controller=None, trajectory=None, duration=None, dt=None, integrator=None):
    return SimulationSetup(
        controller=controller or config.controller.kind,
        trajectory=trajectory or config.trajectory.name,
        duration_s=duration if duration is not None else config.trajectory.duration_s,
        dt_s=dt if dt is not None else config.simulation.dt_s,
        integrator=integrator or config.simulation.integrator,
    )


def simulate(config: Config, setup: SimulationSetup) -> RunRecord:
    """Run the closed loop for setup.duration_s; refuses a reference that breaks (14)."""
    trajectory = make_trajectory(config.trajectory, setup.trajectory)
    check_condition_14(trajectory, config.controller, setup.duration_s)
    controller = make_controller(setup.controller, RobotModel.from_config(config.robot), config.controller)
    plant = RobotModel.from_config(config.plant_robot())
    step = INTEGRATORS[setup.integrator]
    dt = setup.dt_s
    q: Vec3 = config.simulation.initial_pose
    qdot: Vec3 = config.simulation.initial_velocity
    n = int(round(setup.duration_s / dt))
    rec = RecordBuilder()
    add = rec.add
    for k in range(n + 1):
        t = k * dt
        ref = trajectory.sample(t)
        out = controller.update(q, qdot, ref)
        add(t, q=q, qdot=qdot, q_d=ref.q, qdot_d=ref.qdot, tau=out.tau,
            tau_ct=out.tau_ct, tau_lv=out.tau_lv, f=out.f, a=out.a)
        if k < n:
            q, qdot = step(plant, q, qdot, out.tau, dt)
    c = config.controller
    return rec.build(setup.controller, setup.trajectory, dt, c.lower_bounds, c.upper_bounds)
