"""Tick clocks: when a loop's next tick runs, and what time it stands for.

A clock has four operations, called in this order every tick:

- ``wait(tick)``: return when ``tick`` is due (True), or early on a stop request (False);
- ``time_of(tick)``: the tick's control time [s] since ``start()``;
- ``lateness(tick, now)``: how late the loop woke for it [s];
- ``advance(tick, done)``: ``(next_tick, missed)`` once the tick's work ended at ``done``.

:class:`RealtimeClock` runs on absolute deadlines of the monotonic clock;
:class:`LockstepClock` ticks on an event (fresh data from the other side) and
stands for simulated time. Both take their time sources as arguments, so the
tests drive them with a fake clock. ``wait`` and ``advance`` run inside the
real-time loop: arithmetic only, besides the sleep.
"""

from __future__ import annotations

import time
from typing import Callable

from ..errors import ControlFault
from .setup import sleep_until

LAST_POLL_S = 30e-6  # a poll in the spin stops this long before the deadline: a read takes about 10 us


class RealtimeClock:
    """Deadlines every ``period_s`` from ``start()``; an overrun skips the ticks whose deadlines
    passed and counts them: it never bursts.

    ``wait`` sleeps to ``spin_s`` before the deadline, then spins; while spinning it calls
    ``poll()`` (the loop handles frames as they arrive, as a board's receive interrupt
    would) up to :data:`LAST_POLL_S` before the deadline.
    """

    def __init__(self, period_s: float, spin_s: float = 0.0, poll: Callable[[], object] | None = None,
                 monotonic: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = sleep_until, stop: Callable[[], bool] = lambda: False,
                 align: bool = False, phase_s: float = 0.0):
        self.period_s = period_s
        self.spin_s = spin_s
        self.poll = poll
        self.monotonic = monotonic
        self.sleep = sleep
        self.stop = stop
        self.align = align  # deadlines on whole periods of the monotonic clock (shared by processes)
        self.phase_s = phase_s  # added to every deadline [s]
        self.origin = 0.0

    def start(self) -> None:
        now = self.monotonic()
        # aligned: the first whole period ahead, so that two processes' ticks keep a set phase
        self.origin = (now // self.period_s + 1) * self.period_s if self.align else now

    def deadline(self, tick: int) -> float:
        return self.origin + self.phase_s + tick * self.period_s

    def wait(self, tick: int) -> bool:
        deadline = self.origin + self.phase_s + tick * self.period_s
        self.sleep(deadline - self.spin_s)
        poll, monotonic = self.poll, self.monotonic
        while (now := monotonic()) < deadline:
            if poll is not None and deadline - now > LAST_POLL_S:
                poll()
        return not self.stop()

    def time_of(self, tick: int) -> float:
        return tick * self.period_s

    def lateness(self, tick: int, now: float) -> float:
        return now - (self.origin + self.phase_s + tick * self.period_s)

    def advance(self, tick: int, done: float) -> tuple[int, int]:
        """The next tick whose deadline is still ahead of ``done``, and how many were skipped."""
        passed = int((done - self.origin - self.phase_s) / self.period_s)  # the last deadline behind us
        missed = passed - tick if passed > tick else 0
        return tick + 1 + missed, missed


class LockstepClock:
    """Ticks when ``ready()`` says the other side has answered; time is simulated: tick x period.

    ``wait`` calls ``pump(timeout)`` (receive and handle one frame) until ``ready()``,
    and raises :class:`~omr_rt.errors.ControlFault` with ``timeout_message`` if that
    takes more than ``timeout_s`` of wall time (None: wait for ever). ``sim_time`` is
    the time of the tick being waited for, for components that stamp what they see.
    """

    def __init__(self, period_s: float, ready: Callable[[], bool], pump: Callable[[float], object],
                 timeout_s: float | None = None, timeout_message: str = "lockstep: no answer",
                 monotonic: Callable[[], float] = time.monotonic, stop: Callable[[], bool] = lambda: False):
        self.period_s = period_s
        self.ready = ready
        self.pump = pump
        self.timeout_s = timeout_s
        self.timeout_message = timeout_message
        self.monotonic = monotonic
        self.stop = stop
        self.sim_time = 0.0

    def start(self) -> None:
        self.sim_time = 0.0

    def wait(self, tick: int) -> bool:
        self.sim_time = tick * self.period_s
        limit = None if self.timeout_s is None else self.monotonic() + self.timeout_s
        while not self.ready():
            if self.stop():
                return False
            wait_s = 0.1
            if limit is not None:
                remaining = limit - self.monotonic()
                if remaining <= 0:
                    raise ControlFault(self.timeout_message)
                wait_s = min(wait_s, remaining)
            self.pump(wait_s)
        return not self.stop()

    def time_of(self, tick: int) -> float:
        return tick * self.period_s

    def lateness(self, tick: int, now: float) -> float:
        return 0.0

    def advance(self, tick: int, done: float) -> tuple[int, int]:
        return tick + 1, 0


class Every:
    """A periodic chore inside a loop (a watchdog ping, a status line): ``due(now)`` is True at the
    first call and then once ``interval_s`` has passed since the last True; an interval of 0 is
    never due. Real-time safe."""

    def __init__(self, interval_s: float):
        self.interval_s = interval_s
        self._next = None

    def due(self, now: float) -> bool:
        if not self.interval_s or (self._next is not None and now < self._next):
            return False
        self._next = now + self.interval_s
        return True
