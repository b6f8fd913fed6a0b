"""Offline closed-loop simulation: controller + plant dynamics, fixed step.

The plant is :class:`~omr_rt.control.model.RobotModel` with the config's [plant]
parameters (which may differ from the controller's nominal [robot] ones),
wheel friction included (:mod:`~omr_rt.control.friction`), as firmware-sim's.
Explicit Euler at dt (the paper's Simulink ode1 at 1 ms) or classical RK4 with
the torque held over the step. Pure: no clocks, no files.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import Config
from ..control.controllers import make_controller
from ..control.integration import INTEGRATORS
from ..control.model import RobotModel, Vec3
from ..control.trajectories import check_condition_14, make_trajectory
from ..metrics.record import RecordBuilder, RunRecord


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
    trajectory = make_trajectory(config.trajectory, setup.trajectory, config.controller)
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
        add(t, q=q, qdot=qdot, q_d=ref.q, qdot_d=ref.qdot, qddot_d=ref.qddot, tau=out.tau,
            tau_ct=out.tau_ct, tau_lv=out.tau_lv, f=out.f, a=out.a)
        if k < n:
            q, qdot = step(plant, q, qdot, out.tau, dt)
    c = config.controller
    return rec.build(setup.controller, setup.trajectory, dt, c.lower_bounds, c.upper_bounds)
