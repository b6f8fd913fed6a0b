"""A run as arrays: what the simulator produces, the daemon logs and replay reads.

Field names follow the MCAP state channel (see :mod:`omr_rt.logs.layout`), so a
record round-trips through a log unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STATE_FIELDS = ("q", "qdot", "q_d", "qdot_d", "qddot_d", "tau", "tau_ct", "tau_lv", "f", "a")


@dataclass
class RunRecord:
    """Per-step samples of one run. ``t`` in s, shape (N,); the rest (N, 3)."""

    controller: str
    trajectory: str
    dt_s: float
    lower_bounds: tuple[float, float, float]
    upper_bounds: tuple[float, float, float]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    tau: np.ndarray
    tau_ct: np.ndarray
    tau_lv: np.ndarray
    f: np.ndarray
    a: np.ndarray
    label: str = ""

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0


class RecordBuilder:
    """Collects samples as tuples (cheap inside a loop) and makes a RunRecord."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.rows: dict[str, list] = {name: [] for name in STATE_FIELDS}

    def add(self, t: float, **vectors) -> None:
        self.t.append(t)
        for name in STATE_FIELDS:
            self.rows[name].append(vectors[name])

    def __len__(self) -> int:
        return len(self.t)

    def build(self, controller, trajectory, dt_s, lower, upper, label="") -> RunRecord:
        arrays = {
            name: np.asarray(rows, dtype=float).reshape(-1, 3) for name, rows in self.rows.items()
        }
        return RunRecord(
            controller=controller,
            trajectory=trajectory,
            dt_s=dt_s,
            lower_bounds=tuple(lower),
            upper_bounds=tuple(upper),
            t=np.asarray(self.t, dtype=float),
            label=label or controller.upper(),
            **arrays,
        )
