"""The statistics of a run on the bus: one code path for ``run --json`` and ``replay --json``.

The daemon feeds :class:`RunStats` tick by tick as it runs; replay feeds the
same methods from a log's channels. Constant memory either way.
"""

from __future__ import annotations

import numpy as np

from .metrics import SummaryAccumulator
from .timing import Histogram

SUMMARY_BLOCK = 1000  # states summarised at a time (numpy), once a second at 1 kHz


class RunStats:
    def __init__(self, controller: str, trajectory: str, period_s: float, lower, upper):
        self.controller, self.trajectory, self.period_s = controller, trajectory, period_s
        self.summary = SummaryAccumulator(controller, trajectory, period_s, lower, upper)
        self.latency = Histogram()
        self.compute = Histogram()
        self.ticks = self.deadline_misses = self.skipped_ticks = 0
        self.frames = {"rx": 0, "tx": 0, "invalid": 0, "dropped": 0, "torque_commands": 0, "foreign": 0,
                       "inconsistent": 0}
        self._block: list = []

    def add_timing(self, wake_latency_us: float, compute_us: float, missed: int) -> None:
        """One tick: a deadline miss is a wake-up later than half a period. Real-time safe."""
        self.ticks += 1
        if wake_latency_us > self.period_s * 5e5:
            self.deadline_misses += 1
        self.skipped_ticks += missed
        self.latency.add(wake_latency_us)
        self.compute.add(compute_us)

    def add_state(self, t, q, qdot, q_d, tau) -> None:
        """One control step (tuples); summarised a block at a time."""
        block = self._block
        block.append((t, q, qdot, q_d, tau))
        if len(block) >= SUMMARY_BLOCK:
            self.flush()

    def flush(self) -> None:
        if self._block:
            t, q, qdot, qd, tau = zip(*self._block)
            self.summary.add(np.array(t), np.array(q), np.array(qdot), np.array(qd), np.array(tau))
            self._block = []

    def result(self, **extra) -> dict:
        self.flush()
        try:
            out = self.summary.result()
        except ValueError:  # no control step ran
            out = {"controller": self.controller, "trajectory": self.trajectory}
        out.update({
            "ticks": self.ticks,
            "deadline_misses": self.deadline_misses,
            "skipped_ticks": self.skipped_ticks,
            "wake_latency_us": self.latency.summary(),
            "compute_us": self.compute.summary(),
            "frames": dict(self.frames),
        })
        out.update(extra)
        return out
