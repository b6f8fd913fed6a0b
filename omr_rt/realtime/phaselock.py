"""Ticks locked to the boards' encoder stream: the deadline just after the data it will use.

The boards send their estimates on their own 1 ms tick; on unrelated clocks a
fixed-period loop uses data anywhere from 0 to one period old. A
:class:`PhaseLockedClock` measures, after each tick, how old the last node's
newest estimate was at the deadline (``arrival()``: its time on the monotonic
clock, or None while some node has sent nothing newer), and moves the phase
of its deadlines so that this age settles at the guard: ``guard_s``, or three
times the arrivals' measured spread where that is more (room for the spread
between nodes and their jitter, so that few estimates come after their tick). Like a PLL's loop filter: the error, wrapped
into half a period, moves the phase by ``gain`` of itself per tick, at most
``max_step`` of a period, so every period stays within [1 - max_step,
1 + max_step] of the configured one (no drift, no bursts, never two ticks in
one period) and a board whose phase jumps (a reboot) is caught again within a
few dozen ticks. The period is the configured one; only its phase follows.

A board's estimate can still come after its deadline (a sender's jitter has a
longer tail than three of its spreads). While locked, ``wait`` then waits for it
(``fresh()``: every node has sent since the last tick), polling, up to
``max_wait_s`` past the deadline, and the tick computes on it: a torque from
data at most that old, at the price of a late tick now and then. The wait is not
wake-up lateness (``lateness`` leaves it out); ``waits`` counts such ticks.

The errors' spread over about a second (``max_jitter_s``) says whether there is
a phase to lock to: past it the clock holds its phase (a fixed period) and
``locked`` is False; it locks again once the stream has settled. Arithmetic
only: real-time safe.
"""

from __future__ import annotations

import math
import time
from typing import Callable

from .clocks import RealtimeClock
from .setup import sleep_until


class PhaseLockedClock(RealtimeClock):
    def __init__(self, period_s: float, arrival: Callable[[], float | None], guard_s: float = 50e-6,
                 gain: float = 0.05, max_step: float = 0.05, max_jitter_s: float | None = None,
                 spin_s: float = 0.0, poll=None, monotonic: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = sleep_until, stop: Callable[[], bool] = lambda: False,
                 on_lock: Callable[[bool], None] | None = None, fresh: Callable[[], bool] | None = None,
                 max_wait_s: float = 0.0, last_arrival: Callable[[], float | None] | None = None):
        super().__init__(period_s, spin_s, poll, monotonic, sleep, stop, align=False)
        self.arrival = arrival
        self.last_arrival = last_arrival
        self.fresh, self.max_wait_s = fresh, max_wait_s
        self.waits = 0  # ticks that waited past their deadline for a late estimate
        self._waited = 0.0  # how long this tick waited [s]
        self.guard_s, self.gain = guard_s, gain
        self.max_step_s = max_step * period_s
        self.max_jitter_s = max_jitter_s if max_jitter_s is not None else 0.2 * period_s
        self.on_lock = on_lock or (lambda locked: None)
        self.locked = False
        self.samples = 0
        self.spread = period_s  # the arrivals' jitter (standard deviation) [s]
        self._last_error: float | None = None
        self._change_square = 0.0  # mean square of the error's change from one tick to the next [s^2]
        self._weight = min(1.0, period_s)  # per tick: a time constant of one second

    def start(self) -> None:
        """As a fixed clock, then a first acquisition: where an estimate has come before the start
        (``last_arrival()``: its time on the monotonic clock, e.g. while arming), the first
        deadline moves forward, by less than a period, to ``guard_s`` after that estimate's phase.
        Otherwise the filter's steps (``max_step`` a tick) took a few dozen ticks to get there, and
        the first ticks of a run computed on data up to a period old."""
        super().start()
        last = self.last_arrival() if self.last_arrival is not None else None
        if last is not None and math.isfinite(last):
            first = self.origin + self.phase_s
            self.phase_s += (last + self.guard_s - first) % self.period_s

    def wait(self, tick: int) -> bool:
        if not super().wait(tick):
            return False
        self._waited = 0.0
        fresh, poll = self.fresh, self.poll
        if not self.locked or fresh is None or self.max_wait_s <= 0.0 or fresh():
            return True
        monotonic = self.monotonic
        began = monotonic()
        limit = began + self.max_wait_s
        while monotonic() < limit:  # the last estimate is late: for a while, wait for it
            if poll is not None:
                poll()
            if fresh():
                break
        self.waits += 1
        self._waited = monotonic() - began
        return not self.stop()

    def lateness(self, tick: int, now: float) -> float:
        """How late the loop woke for the tick [s], less the wait for a late estimate."""
        return super().lateness(tick, now) - self._waited

    def advance(self, tick: int, done: float) -> tuple[int, int]:
        arrival = self.arrival()
        if arrival is not None:
            self._track(self.origin + self.phase_s + tick * self.period_s - arrival)
        return super().advance(tick, done)

    @property
    def guard(self) -> float:
        """How long before the deadline the last node's estimate is due [s]."""
        return min(max(self.guard_s, 3.0 * self.spread), 0.5 * self.period_s) if self.locked else self.guard_s

    def _track(self, age: float) -> None:
        """One measurement: the last node's data was ``age`` [s] old at the deadline."""
        period = self.period_s
        error = (age - self.guard + 0.5 * period) % period - 0.5 * period  # wrapped into [-T/2, T/2)
        self.samples += 1
        w = max(self._weight, 1.0 / self.samples)
        # the jitter, from the change between ticks (a smooth approach to the lock, or a drift, hardly
        # changes the error from one tick to the next; white jitter of sigma changes it by sigma sqrt 2)
        if self._last_error is not None:
            change = error - self._last_error
            self._change_square += w * (change * change - self._change_square)
            self.spread = math.sqrt(0.5 * self._change_square)
        self._last_error = error
        steady = self.samples > 20 and self.spread < self.max_jitter_s
        if steady != self.locked and (steady or self.spread > 1.5 * self.max_jitter_s):
            self.locked = steady
            self.on_lock(steady)
        elif self.samples == 200 and not self.locked:  # never locked: say it once
            self.on_lock(False)
        if self.locked or self.samples <= 20:
            step = -self.gain * error
            self.phase_s += max(-self.max_step_s, min(self.max_step_s, step))
