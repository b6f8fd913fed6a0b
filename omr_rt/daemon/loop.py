"""One loop for every phase of the daemon: wait -> read -> the phase's work -> bookkeeping.

The controller manager's loop of ros2_control. The clock is a policy
(:mod:`omr_rt.realtime.clocks`: fixed period or lockstep) and the phase says
what a tick does (:mod:`omr_rt.daemon.phases`: wait for heartbeats, arm,
control). Every phase shares the rest: the log hand-over, the systemd
watchdog and status, the stop test.

Per tick, on the real-time path:
  ``clock.wait(tick)``        sleep (and spin, handling frames) to the deadline, or wait for data
  ``read()``                  drain the received frames without blocking
  ``phase.tick(...)``         the phase's work; for control: check -> update -> write
  ``clock.advance(...)``      the next tick; an overrun skips ticks, it never bursts
  ``phase.after(...)``        bookkeeping with the tick's timing, after the torques are on the bus
  ``housekeeping(done)``      log hand-over, watchdog ping, status line
"""

from __future__ import annotations

import time
from typing import Callable


class Phase:
    """What one phase does per tick. ``tick`` is timed (compute time); ``after`` is not.
    A phase sets ``over`` when its goal is reached; errors are raised (ControlFault)."""

    name = ""
    over = False

    def tick(self, tick: int, t: float, now: float) -> None:
        """The tick's work: ``t`` control time [s], ``now`` the hardware's clock [s]."""
        raise NotImplementedError

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        """Bookkeeping after the tick's work (its outputs are on the bus by now)."""


class Loop:
    def __init__(self, read: Callable[[], float], housekeeping: Callable[[float], None],
                 monotonic: Callable[[], float] = time.monotonic):
        self.read = read
        self.housekeeping = housekeeping
        self.monotonic = monotonic

    def run(self, phase: Phase, clock, stop: Callable[[], bool]) -> bool:
        """Run ``phase`` on ``clock`` until it is over (True) or ``stop()`` says to stop at once
        (False); a phase with a stop of its own (the controlled stop) gets a ``stop`` that asks
        only for the immediate one."""
        read, monotonic, housekeeping = self.read, self.monotonic, self.housekeeping
        clock.start()
        tick = 0
        while True:
            if not clock.wait(tick):
                return False
            wake = monotonic()
            now = read()  # the hardware's clock: monotonic in real time, simulated time in lockstep
            phase.tick(tick, clock.time_of(tick), now)
            done = monotonic()
            next_tick, missed = clock.advance(tick, done)
            phase.after(tick, next_tick, clock.lateness(tick, wake), done - wake, missed)
            housekeeping(done)
            if phase.over:
                return True
            if stop():
                return False
            tick = next_tick
