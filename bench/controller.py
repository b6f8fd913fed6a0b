"""One BV update (eq. 22) in plain floats, beside the numpy transcription of the paper's matrices."""

from __future__ import annotations

import math
import time

from omr_rt import config as config_mod
from omr_rt.control import numpy_oracle
from omr_rt.control.controllers import make_controller
from omr_rt.control.model import RobotModel
from omr_rt.control.trajectories import make_trajectory

from .common import Row, median_of


def rows() -> list[Row]:
    cfg = config_mod.from_dict({})
    bv = make_controller("bv", RobotModel.from_config(cfg.robot), cfg.controller)
    refs = [make_trajectory(cfg.trajectory).sample(k * 1e-3) for k in range(2000)]
    states = [((0.1 * math.sin(k), 0.2, 0.3), (0.24, -0.19, 0.29)) for k in range(2000)]
    c = cfg.controller
    kp, kd = c.gains

    def ours():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            bv.update(q, v, r)
        return (time.perf_counter() - start) / len(refs) * 1e6

    def numpy_matrices():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            numpy_oracle.bounded_velocity(cfg.robot, kp, kd, c.lower_bounds, c.upper_bounds, c.delta, c.lambda_,
                                          q, v, r.q, r.qdot, r.qddot)
        return (time.perf_counter() - start) / len(refs) * 1e6

    return [Row("BV controller update [us]", median_of(ours, 9), median_of(numpy_matrices, 5),
                "numpy matrices + np.linalg.inv", "<= 10")]
