"""The summary of a run: one code path for simulate, run and replay.

All lists are per axis (x, y, phi). Times in s, velocities in m/s and rad/s,
torques in N m, errors in m and rad. A time is ``None`` when the condition
never settles within the run.
"""

from __future__ import annotations

import numpy as np

from .record import RunRecord

CONVERGENCE_TOLERANCE = 0.01  # m or rad, per axis


class SummaryAccumulator:
    """The summary keys of ``omr-rt simulate --json``, computed over chunks.

    ``add`` takes consecutive samples as arrays (t (N,), the rest (N, 3)), so a
    run of any length is summarised in constant memory: the simulator passes
    its whole record at once, the daemon and replay pass a block at a time.
    """

    def __init__(self, controller: str, trajectory: str, dt_s: float, lower, upper):
        self.controller, self.trajectory, self.dt_s = controller, trajectory, dt_s
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.t_first = None
        self.t_last = None
        self.max_abs_velocity = np.zeros(3)
        self.max_violation = np.zeros(3)
        self.max_abs_torque = np.zeros(3)
        self.last_error = np.zeros(3)
        self.violation_ends = None  # time of the first sample after the last violation
        self.divergence_ends = None  # ... after the last position error >= tolerance
        self.samples = 0

    @staticmethod
    def _after_last(t: np.ndarray, bad: np.ndarray, previous):
        """The time after the last bad sample; "next" if that is this block's last sample."""
        if not bad.any():
            return previous
        last = int(np.nonzero(bad)[0][-1])
        return float(t[last + 1]) if last + 1 < len(t) else "next"

    def add(self, t, q, qdot, q_d, tau) -> None:
        t = np.asarray(t, dtype=float)
        if len(t) == 0:
            return
        qdot, tau = np.asarray(qdot, dtype=float), np.asarray(tau, dtype=float)
        error = np.asarray(q, dtype=float) - np.asarray(q_d, dtype=float)
        if self.t_first is None:
            self.t_first = float(t[0])
        # a condition still bad at the end of the previous block ends at this block's start
        if self.violation_ends == "next":
            self.violation_ends = float(t[0])
        if self.divergence_ends == "next":
            self.divergence_ends = float(t[0])
        self.t_last = float(t[-1])
        self.samples += len(t)
        violation = np.maximum(np.maximum(qdot - self.upper, 0.0), np.maximum(self.lower - qdot, 0.0))
        np.maximum(self.max_abs_velocity, np.abs(qdot).max(axis=0), out=self.max_abs_velocity)
        np.maximum(self.max_violation, violation.max(axis=0), out=self.max_violation)
        np.maximum(self.max_abs_torque, np.abs(tau).max(axis=0), out=self.max_abs_torque)
        self.last_error = np.abs(error[-1])
        self.violation_ends = self._after_last(t, (violation > 0).any(axis=1), self.violation_ends)
        self.divergence_ends = self._after_last(
            t, (np.abs(error) >= CONVERGENCE_TOLERANCE).any(axis=1), self.divergence_ends)

    def _settled(self, ends) -> float | None:
        if ends is None:
            return 0.0
        if ends == "next":
            return None  # still bad at the last sample
        return round(ends - self.t_first, 9)

    def result(self) -> dict:
        if self.samples == 0:
            raise ValueError("empty run")
        return {
            "controller": self.controller,
            "trajectory": self.trajectory,
            "duration_s": round(self.t_last - self.t_first, 9),
            "dt_s": self.dt_s,
            "lower_bounds": self.lower.tolist(),
            "upper_bounds": self.upper.tolist(),
            "max_abs_velocity": self.max_abs_velocity.tolist(),
            "max_bound_violation": self.max_violation.tolist(),
            "time_inside_bounds_s": self._settled(self.violation_ends),
            "time_to_converge_s": self._settled(self.divergence_ends),
            "max_abs_torque": self.max_abs_torque.tolist(),
            "final_position_error": self.last_error.tolist(),
        }


def summarize(rec: RunRecord) -> dict:
    """The summary of a whole :class:`RunRecord`."""
    acc = SummaryAccumulator(rec.controller, rec.trajectory, rec.dt_s, rec.lower_bounds, rec.upper_bounds)
    acc.add(rec.t, rec.q, rec.qdot, rec.q_d, rec.tau)
    return acc.result()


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
