"""The summary of a run: one code path for simulate, run and replay.

All lists are per axis (x, y, phi). Times in s, velocities in m/s and rad/s,
torques in N m, errors in m and rad. A time is ``None`` when the condition
never settles within the run.
"""

from __future__ import annotations

import numpy as np

from .record import RunRecord

CONVERGENCE_TOLERANCE = 0.01  # m or rad, per axis


def _settle_time(t: np.ndarray, bad: np.ndarray) -> float | None:
    """Time after which ``bad`` is never true again (None if bad at the end)."""
    if not bad.any():
        return 0.0
    last = int(np.nonzero(bad)[0][-1])
    if last + 1 >= len(t):
        return None
    return float(t[last + 1] - t[0])


def summarize(rec: RunRecord) -> dict:
    """The summary keys of ``omr-rt simulate --json`` (and of run and replay)."""
    lower = np.asarray(rec.lower_bounds)
    upper = np.asarray(rec.upper_bounds)
    if len(rec.t) == 0:
        raise ValueError("empty run")
    over = np.maximum(rec.qdot - upper, 0.0)
    under = np.maximum(lower - rec.qdot, 0.0)
    violation = np.maximum(over, under)
    error = rec.q - rec.q_d
    return {
        "controller": rec.controller,
        "trajectory": rec.trajectory,
        "duration_s": round(rec.duration_s, 9),
        "dt_s": rec.dt_s,
        "lower_bounds": list(map(float, lower)),
        "upper_bounds": list(map(float, upper)),
        "max_abs_velocity": np.abs(rec.qdot).max(axis=0).tolist(),
        "max_bound_violation": violation.max(axis=0).tolist(),
        "time_inside_bounds_s": _settle_time(rec.t, (violation > 0).any(axis=1)),
        "time_to_converge_s": _settle_time(rec.t, (np.abs(error) >= CONVERGENCE_TOLERANCE).any(axis=1)),
        "max_abs_torque": np.abs(rec.tau).max(axis=0).tolist(),
        "final_position_error": np.abs(error[-1]).tolist(),
    }


def format_table(summaries: list[dict]) -> str:
    """A plain-text table of summaries side by side (one column per run)."""

    def vec(v, fmt="{:.4f}"):
        return "[" + ", ".join(fmt.format(x) for x in v) + "]"

    def opt(v):
        return "never" if v is None else f"{v:.3f}"

    rows = [
        ("controller", [s["controller"] for s in summaries]),
        ("trajectory", [s["trajectory"] for s in summaries]),
        ("duration [s]", [f"{s['duration_s']:.3f}" for s in summaries]),
        ("bounds lower", [vec(s["lower_bounds"], "{:.3f}") for s in summaries]),
        ("bounds upper", [vec(s["upper_bounds"], "{:.3f}") for s in summaries]),
        ("max |qdot|", [vec(s["max_abs_velocity"]) for s in summaries]),
        ("max violation", [vec(s["max_bound_violation"]) for s in summaries]),
        ("inside bounds after [s]", [opt(s["time_inside_bounds_s"]) for s in summaries]),
        ("converged after [s]", [opt(s["time_to_converge_s"]) for s in summaries]),
        ("max |tau| [N m]", [vec(s["max_abs_torque"], "{:.3f}") for s in summaries]),
        ("final |error|", [vec(s["final_position_error"], "{:.5f}") for s in summaries]),
    ]
    width = max(len(name) for name, _ in rows)
    cols = [max(len(v[i]) for _, v in rows) for i in range(len(summaries))]
    lines = []
    for name, values in rows:
        cells = "  ".join(v.ljust(c) for v, c in zip(values, cols))
        lines.append(f"{name.ljust(width)}  {cells}".rstrip())
    return "\n".join(lines)
