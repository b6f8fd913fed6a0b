"""``make bench``: speed figures, median of repeated runs, each beside its baseline.

Run a subset with ``python bench/run.py controller simulator``. Each section
returns rows (figure, value, baseline, baseline name, target).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from omr_rt import config as config_mod, reference  # noqa: E402
from omr_rt.controllers import make_controller  # noqa: E402
from omr_rt.model import RobotModel  # noqa: E402
from omr_rt.simulator import setup_from, simulate  # noqa: E402
from omr_rt.trajectories import make_trajectory  # noqa: E402

SECTIONS: dict = {}


def section(fn):
    SECTIONS[fn.__name__] = fn
    return fn


def median_of(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


@section
def controller():
    cfg = config_mod.from_dict({})
    bv = make_controller("bv", RobotModel.from_config(cfg.robot), cfg.controller)
    traj = make_trajectory(cfg.trajectory)
    refs = [traj.sample(k * 1e-3) for k in range(2000)]
    states = [((0.1 * np.sin(k), 0.2, 0.3), (0.24, -0.19, 0.29)) for k in range(2000)]
    c = cfg.controller
    kp, kd = c.gains

    def ours():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            bv.update(q, v, r)
        return (time.perf_counter() - start) / len(refs) * 1e6

    def numpy_matrix():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            reference.bounded_velocity(cfg.robot, kp, kd, c.lower_bounds, c.upper_bounds, c.delta,
                                       c.lambda_, q, v, r.q, r.qdot, r.qddot)
        return (time.perf_counter() - start) / len(refs) * 1e6

    return [("BV controller update [us]", median_of(ours, 9), median_of(numpy_matrix, 5),
             "numpy matrices + np.linalg.inv", "<= 10")]


@section
def simulator():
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
        M_inv = np.linalg.inv(reference.inertia_matrix(robot))
        q, v = np.zeros(3), np.zeros(3)
        start = time.perf_counter()
        out = []
        for k in range(25001):
            r = traj.sample(k * 1e-3)
            tau, _, _ = reference.bounded_velocity(robot, kp, kd, c.lower_bounds, c.upper_bounds,
                                                   c.delta, c.lambda_, q, v, r.q, r.qdot, r.qddot)
            out.append(tau)
            acc = M_inv @ (reference.input_matrix(robot, q[2]) @ tau - reference.coriolis_matrix(robot, v) @ v)
            q, v = q + 1e-3 * v, v + 1e-3 * acc
        return time.perf_counter() - start

    return [("25 s daisy, BV, 1 ms Euler [s]", median_of(ours, 5), median_of(numpy_loop, 3),
             "same loop with numpy matrices", "<= 0.5")]


def main(names) -> int:
    rows = []
    for name in names or SECTIONS:
        if name not in SECTIONS:
            print(f"bench: unknown section {name!r} (known: {', '.join(SECTIONS)})", file=sys.stderr)
            return 2
        print(f"... {name}", file=sys.stderr, flush=True)
        rows.extend(SECTIONS[name]())
    header = ("figure", "ours (median)", "baseline (median)", "ratio", "baseline", "target")
    table = [header]
    for figure, value, base, base_name, target in rows:
        ratio = f"{base / value:.1f}x" if base and value else "-"
        fmt = lambda x: "-" if x is None else (f"{x:.3g}" if isinstance(x, float) else str(x))  # noqa: E731
        table.append((figure, fmt(value), fmt(base), ratio, base_name, target))
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    for n, row in enumerate(table):
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        if n == 0:
            print("  ".join("-" * w for w in widths))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
