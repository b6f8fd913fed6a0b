"""Loop timing statistics in constant memory: a 1 us histogram plus the exact maximum.

``add`` is real-time safe (an index and an increment); percentiles are read at
the end. Values past the top bin are kept in the last bin and in ``maximum``.
"""

from __future__ import annotations

from array import array


class Histogram:
    def __init__(self, top_us: int = 20_000):
        self.counts = array("Q", bytes(8 * (top_us + 1)))
        self.top = top_us
        self.n = 0
        self.maximum = 0.0

    def add(self, value_us: float) -> None:
        index = int(value_us) if value_us > 0 else 0
        self.counts[index if index < self.top else self.top] += 1
        self.n += 1
        if value_us > self.maximum:
            self.maximum = value_us

    def percentile(self, p: float) -> float:
        """The upper edge of the bin holding the p-th percentile [us]; 0 if empty."""
        if self.n == 0:
            return 0.0
        rank = p / 100.0 * self.n
        seen = 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen >= rank and count:
                return float(min(index + 1, self.maximum))
        return self.maximum

    def summary(self) -> dict:
        return {"p50": self.percentile(50), "p99": self.percentile(99), "max": round(self.maximum, 1)}
