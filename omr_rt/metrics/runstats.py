"""The statistics of a run on the bus: one code path for ``run --json`` and ``replay --json``.

The daemon feeds :class:`RunStats` tick by tick as it runs; replay feeds the
same methods from a log's channels. Constant memory either way.
"""

from __future__ import annotations

from array import array

import numpy as np

from .summary import SummaryAccumulator
from .histogram import Histogram

SUMMARY_BLOCK = 1000  # states summarised at a time (numpy), once a second at 1 kHz: about 0.1 ms
_FIELDS = 13  # t, q (3), qdot (3), q_d (3), tau (3)


class RunStats:
    def __init__(self, controller: str, trajectory: str, period_s: float, lower, upper):
        self.controller, self.trajectory, self.period_s = controller, trajectory, period_s
        self.summary = SummaryAccumulator(controller, trajectory, period_s, lower, upper)
        self.latency = Histogram()
        self.compute = Histogram()
        self.data_age = Histogram()
        self.ticks = self.deadline_misses = self.skipped_ticks = 0
        self.frames = {"rx": 0, "tx": 0, "invalid": 0, "dropped": 0, "torque_commands": 0, "foreign": 0,
                       "inconsistent": 0, "send_errors": 0}
        self._block = array("d")  # SUMMARY_BLOCK rows of _FIELDS floats

    def add_data_age(self, data_age_us: float) -> None:
        """The age of the oldest estimate a tick used, when its torques went out. Real-time safe."""
        self.data_age.add(data_age_us)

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
        block.append(t)
        block.extend(q)
        block.extend(qdot)
        block.extend(q_d)
        block.extend(tau)
        if len(block) >= SUMMARY_BLOCK * _FIELDS:
            self.flush()

    def flush(self) -> None:
        if self._block:
            rows = np.frombuffer(self._block, dtype=float).reshape(-1, _FIELDS)
            self.summary.add(rows[:, 0], rows[:, 1:4], rows[:, 4:7], rows[:, 7:10], rows[:, 10:13])
            self._block = array("d")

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
            "data_age_us": self.data_age.summary(),
            "frames": dict(self.frames),
        })
        out.update(extra)
        return out
