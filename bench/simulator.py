"""The offline simulator's 25 s daisy at 1 ms Euler, beside the same loop with numpy matrices."""

from __future__ import annotations

import time

import numpy as np

from omr_rt import config as config_mod
from omr_rt.analysis.simulator import setup_from, simulate
from omr_rt.control import numpy_oracle
from omr_rt.control.trajectories import make_trajectory

from .common import Row, median_of


def rows() -> list[Row]:
    cfg = config_mod.from_dict({})
    setup = setup_from(cfg, controller="bv")

    def ours():
        start = time.perf_counter()
        simulate(cfg, setup)
        return time.perf_counter() - start

    def numpy_loop():
        traj = make_trajectory(cfg.trajectory)
        c, robot = cfg.controller, cfg.robot
        kp, kd = c.gains
        inertia_inverse = np.linalg.inv(numpy_oracle.inertia_matrix(robot))
        q, v = np.zeros(3), np.zeros(3)
        start = time.perf_counter()
        for k in range(25001):
            r = traj.sample(k * 1e-3)
            tau, _, _ = numpy_oracle.bounded_velocity(robot, kp, kd, c.lower_bounds, c.upper_bounds, c.delta,
                                                      c.lambda_, q, v, r.q, r.qdot, r.qddot)
            force = numpy_oracle.input_matrix(robot, q[2]) @ tau - numpy_oracle.coriolis_matrix(robot, v) @ v
            q, v = q + 1e-3 * v, v + 1e-3 * (inertia_inverse @ force)
        return time.perf_counter() - start

    return [Row("25 s daisy, BV, 1 ms Euler [s]", median_of(ours, 5), median_of(numpy_loop, 3),
                "same loop with numpy matrices", "<= 0.5")]
