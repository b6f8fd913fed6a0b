"""The daemon's one loop on a fake clock: an overrun skips ticks, never bursts, and counts them exactly."""

import random

import pytest

from omr_rt.daemon.loop import Loop, Phase
from omr_rt.metrics.runstats import RunStats
from omr_rt.realtime.clocks import LockstepClock, RealtimeClock

from test_clocks import ORIGIN, PERIOD, FakeTime


class Work(Phase):
    """A phase whose tick takes ``work_s(tick)`` of fake time; over after ``until`` s of control time."""

    name = "WORK"

    def __init__(self, time, work_s, until):
        self.time, self.work_s, self.until = time, work_s, until
        self.ticks = []  # (tick, control time, hardware time, wake time)
        self.afters = []  # (tick, next_tick, lateness_s, compute_s, missed)

    def tick(self, tick, t, now):
        assert len(self.ticks) < 100_000, "the loop does not end"
        self.ticks.append((tick, t, now, self.time.now))
        self.time.now += self.work_s(tick)

    def after(self, tick, next_tick, lateness_s, compute_s, missed):
        self.afters.append((tick, next_tick, lateness_s, compute_s, missed))
        if next_tick * PERIOD >= self.until - 1e-9:
            self.over = True


def run(work_s, until=0.02, stop=lambda: False):
    time = FakeTime()
    housekeeping = []
    loop = Loop(read=time.monotonic, housekeeping=housekeeping.append, monotonic=time.monotonic)
    phase = Work(time, work_s, until)
    clock = RealtimeClock(PERIOD, monotonic=time.monotonic, sleep=time.sleep_until)
    finished = loop.run(phase, clock, stop)
    return finished, phase, housekeeping, clock


def test_on_time_ticks_run_every_period_and_none_is_skipped():
    finished, phase, housekeeping, clock = run(lambda tick: 0.0002)
    assert finished is True
    assert [t[0] for t in phase.ticks] == list(range(20))
    assert all(a[4] == 0 for a in phase.afters)
    assert [a[2] for a in phase.afters] == [0.0] * 20  # woke at each deadline exactly
    assert [a[3] for a in phase.afters] == [pytest.approx(0.0002, abs=1e-12)] * 20
    assert housekeeping == [pytest.approx(clock.deadline(k) + 0.0002, abs=1e-12) for k in range(20)]


def test_an_overrun_skips_exactly_the_ticks_whose_deadlines_passed():
    """Tick 5 takes 3.5 periods: it ends 3.5 ms after its deadline, past those of ticks 6, 7 and 8.
    Those three are skipped and counted; tick 9 runs at its own deadline; no tick runs late."""
    finished, phase, _, clock = run(lambda tick: 0.0035 if tick == 5 else 0.0002)
    assert finished is True
    ran = [t[0] for t in phase.ticks]
    assert ran == [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
    assert [(a[0], a[1], a[4]) for a in phase.afters if a[4]] == [(5, 9, 3)]
    assert sum(a[4] for a in phase.afters) == 3
    assert len(ran) + 3 == 20  # every period is either run once or counted as skipped
    # never two ticks for one period: each woke at its own deadline, one period or more apart
    wakes = [t[3] for t in phase.ticks]
    assert wakes == [clock.deadline(k) for k in ran]
    assert min(b - a for a, b in zip(wakes, wakes[1:])) >= PERIOD - 1e-12
    assert [a[2] for a in phase.afters] == [0.0] * len(ran)
    # control time is the tick's, not the wall clock's
    assert [t[1] for t in phase.ticks] == [pytest.approx(k * PERIOD, abs=1e-15) for k in ran]


def test_an_overrun_of_just_over_a_period_skips_one():
    _, phase, _, _ = run(lambda tick: 0.0012 if tick == 3 else 0.0001)
    assert [t[0] for t in phase.ticks][:6] == [0, 1, 2, 3, 5, 6]
    assert [a[4] for a in phase.afters][:5] == [0, 0, 0, 1, 0]


def test_random_overruns_are_counted_exactly_and_never_burst():
    """2 s of ticks, 10 % of them overrunning by 1-5 periods: the skipped ticks the loop reports
    are exactly the periods it did not run, and RunStats counts them as it is told."""
    rng = random.Random(11)
    work = {k: rng.uniform(1.05, 5.95) * PERIOD for k in range(2000) if rng.random() < 0.1}
    finished, phase, housekeeping, clock = run(lambda tick: work.get(tick, 0.0003), until=2.0)
    ran = [t[0] for t in phase.ticks]
    missed = [a[4] for a in phase.afters]
    assert finished is True and ran[-1] == 1999
    assert len(ran) + sum(missed) == 2000
    assert len(set(ran)) == len(ran) == len(housekeeping)
    for (tick, next_tick, lateness, _, skipped), later in zip(phase.afters, ran[1:]):
        assert later == next_tick == tick + 1 + skipped
        assert lateness == 0.0
        # it skipped a tick only if that tick's deadline had passed when the work ended
        if skipped:
            assert clock.deadline(next_tick - 1) <= clock.deadline(tick) + work[tick] < clock.deadline(next_tick)
    stats = RunStats("bv", "daisy", PERIOD, (-1, -1, -1), (1, 1, 1))
    for _, _, lateness, compute, skipped in phase.afters:
        stats.add_timing(lateness * 1e6, compute * 1e6, skipped)
    assert stats.ticks == len(ran) and stats.skipped_ticks == sum(missed) and stats.deadline_misses == 0
    # 1-5 per overrun that ran, as drawn (the work of a skipped tick never happens)
    assert sum(missed) == sum(int(work[tick] / PERIOD) for tick in ran if tick in work) == 467


def test_a_stop_request_ends_the_loop_after_the_tick_and_its_bookkeeping():
    stops = iter([False, False, True])
    finished, phase, housekeeping, _ = run(lambda tick: 0.0001, stop=lambda: next(stops))
    assert finished is False
    assert [t[0] for t in phase.ticks] == [0, 1, 2] and len(phase.afters) == 3 and len(housekeeping) == 3


def test_a_clock_that_says_stop_runs_no_tick():
    time = FakeTime()
    loop = Loop(read=time.monotonic, housekeeping=lambda done: None, monotonic=time.monotonic)
    phase = Work(time, lambda tick: 0.0, 1.0)
    assert loop.run(phase, RealtimeClock(PERIOD, monotonic=time.monotonic, sleep=time.sleep_until,
                                         stop=lambda: True), lambda: False) is False
    assert phase.ticks == []


def test_lockstep_ticks_never_skip_however_long_a_tick_takes():
    time = FakeTime(now=ORIGIN)
    loop = Loop(read=lambda: 0.0, housekeeping=lambda done: None, monotonic=time.monotonic)
    phase = Work(time, lambda tick: 0.5, 0.01)  # half a second of wall time per 1 ms tick
    def pump(timeout):
        raise AssertionError("pumped although every answer was there")

    clock = LockstepClock(PERIOD, ready=lambda: True, pump=pump, monotonic=time.monotonic)
    assert loop.run(phase, clock, lambda: False) is True
    assert [t[0] for t in phase.ticks] == list(range(10))
    assert [(a[2], a[4]) for a in phase.afters] == [(0.0, 0)] * 10
