"""RTR requests for the boards' telemetry, spread evenly over time.

Each of the :data:`~omr_rt.canbus.cansimple.TELEMETRY` messages is asked of
each board at ``rate_hz``: N boards x 6 messages x rate requests a second,
one every 1 / (6 N rate) s in a fixed round, so the bus sees a steady trickle
and no burst. :meth:`TelemetryPoller.due` is called once per loop tick, after
the tick's timed part; after a stall it asks for at most :data:`MAX_PER_CALL`
and skips the rest, as the loop skips missed ticks. Pure arithmetic.
"""

from __future__ import annotations

from ..canbus.cansimple import TELEMETRY

MAX_PER_CALL = 3


class TelemetryPoller:
    def __init__(self, node_ids, rate_hz: float):
        self.round = [(node, cls.CMD) for cls in TELEMETRY for node in node_ids]
        self.interval_s = 1.0 / (rate_hz * len(self.round)) if rate_hz and self.round else 0.0
        self.next_s: float | None = None
        self.index = 0

    def due(self, now: float) -> list[tuple[int, int]]:
        """(node, cmd) to ask for now [s]; none when the rate is 0."""
        if not self.interval_s:
            return []
        if self.next_s is None:
            self.next_s = now
        out = []
        while now >= self.next_s and len(out) < MAX_PER_CALL:
            out.append(self.round[self.index])
            self.index = (self.index + 1) % len(self.round)
            self.next_s += self.interval_s
        if now >= self.next_s:  # a stall: skip what is missed rather than burst
            self.next_s = now + self.interval_s
        return out
