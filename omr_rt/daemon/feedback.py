"""What the host knows of one axis, and whether a new encoder estimate fits it.

Owned and updated by the hardware component (:mod:`omr_rt.daemon.hardware`);
the safety monitor and the loop only read it. Real-time safe.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

from ..canbus import cansimple as cs

INCONSISTENT_KEPT = 256  # times of rejected estimates kept per axis


@dataclass
class AxisFeedback:
    """What the host knows of one axis. Times are time.monotonic() [s]."""

    node_id: int
    wheel_per_motor_rev: float = 2 * math.pi  # rad at the wheel per rev at the motor: direction * 2 pi / gear
    wheel_angle_rad: float = 0.0
    wheel_speed_rad_s: float = 0.0
    encoder_time: float = -math.inf
    encoder_stamp: float = 0.0  # the newest accepted estimate's bus timestamp (time.time() domain) [s]
    encoder_count: int = 0  # estimates accepted so far
    axis_state: int = cs.AxisState.UNDEFINED
    axis_error: int = 0
    heartbeat_time: float = -math.inf
    heartbeat_count: int = 0  # heartbeats received so far
    # the estimate checks: last accepted and last received (pos [rev], vel [rev/s], time)
    accepted: tuple | None = None
    received: tuple | None = None
    inconsistent: int = 0
    inconsistent_times: collections.deque = field(default_factory=lambda: collections.deque(maxlen=INCONSISTENT_KEPT))

    def inconsistent_burst(self, count: int, window_s: float, now: float) -> bool:
        """More than ``count`` estimates rejected as not fitting the motion within the last
        ``window_s`` (``count`` < :data:`INCONSISTENT_KEPT`). Real-time safe: O(1)."""
        times = self.inconsistent_times
        return len(times) > count and now - times[-1 - count] < window_s


def fits(previous, pos: float, vel: float, now: float, min_dt: float) -> bool:
    """Could the axis have moved from ``previous`` (pos, vel, time) to ``pos``? rev at the motor.

    A bound, not a prediction: receive times only bound the time between two
    estimates from above (estimates queued behind a stall arrive together), so
    the position may move at most what the speeds allow in that time, never
    less than one board period, with 25 % and 5 mrev to spare."""
    p0, v0, t0 = previous
    dt = max(now - t0, min_dt)
    return abs(pos - p0) <= 0.005 + 0.625 * (abs(v0) + abs(vel)) * dt
