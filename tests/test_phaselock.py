"""The phase-locked tick on a fake clock and a fake encoder stream: convergence from any phase,
drift, a phase jump, jitter, and the periods it makes."""

import math
import random

import pytest

from omr_rt.realtime.phaselock import PhaseLockedClock

T = 1e-3
GUARD = 60e-6


class Stream:
    """The boards' estimates: the last node's arrives at phase + n * T * (1 + drift) (+ jitter)."""

    def __init__(self, phase_s, drift_ppm=0.0, jitter_s=0.0, seed=1):
        self.phase, self.period, self.jitter = phase_s, T * (1 + drift_ppm * 1e-6), jitter_s
        self.rng = random.Random(seed)
        self.seen = -1
        self.now = 0.0

    def newest(self):
        """The newest arrival at ``now``, and its index."""
        n = math.floor((self.now - self.phase) / self.period)
        arrival = self.phase + n * self.period + (self.rng.uniform(-self.jitter, self.jitter) if self.jitter else 0.0)
        while arrival > self.now:  # jittered past the read: the one before
            n -= 1
            arrival = self.phase + n * self.period
        return arrival, n

    def arrival(self):
        arrival, n = self.newest()
        if n == self.seen:
            return None
        self.seen = n
        return arrival


def run(stream, ticks, jump_at=None, jump_s=0.0, acquire=False):
    """The loop as it uses the clock: wait, the tick's work (40 us), advance. Per tick: (deadline, age).
    ``acquire``: the clock is told when the last estimate before its start came."""
    clock = PhaseLockedClock(T, stream.arrival, guard_s=GUARD, monotonic=lambda: stream.now,
                             sleep=lambda until: setattr(stream, "now", max(stream.now, until)),
                             last_arrival=(lambda: stream.newest()[0]) if acquire else None)
    clock.start()
    out, tick = [], 0
    while tick < ticks:
        if jump_at is not None and tick == jump_at:
            stream.phase += jump_s  # a board rebooted: its clock starts again elsewhere
        clock.wait(tick)
        deadline = clock.deadline(tick)
        out.append((deadline, deadline - stream.newest()[0], clock.locked))
        stream.now += 40e-6
        tick, _ = clock.advance(tick, stream.now)
    return out, clock


@pytest.mark.parametrize("phase_ms", [0.1, 0.5, 0.9, 0.0, 0.97])
def test_it_locks_from_any_phase_and_the_data_is_guard_old(phase_ms):
    ticks, clock = run(Stream(phase_ms * 1e-3 + 10.0), 500)
    ages = [age for _, age, _ in ticks[200:]]
    assert clock.locked and max(abs(a - GUARD) for a in ages) < 2e-6


@pytest.mark.parametrize("phase_ms", [0.1, 0.5, 0.9, 0.0, 0.97])
def test_told_the_last_estimate_before_it_starts_it_is_locked_from_the_first_tick(phase_ms):
    """A run starts after arming, when estimates have come for a while: the first deadline is placed
    guard after their phase, no more than a period after the start (the filter alone needs a few
    dozen ticks, computing on data up to a period old meanwhile)."""
    stream = Stream(phase_ms * 1e-3 + 10.0)
    stream.now = 10.0123  # the last estimate before the start came up to a period ago
    ticks, _ = run(stream, 50, acquire=True)
    assert all(abs(age - GUARD) < 1e-9 for _, age, _ in ticks)
    assert 10.0123 <= ticks[0][0] < 10.0123 + T


def test_it_follows_a_drifting_board():
    ticks, clock = run(Stream(10.0004, drift_ppm=100.0), 60_000)  # 60 s: the phase moves 6 ms, six periods
    ages = [age for _, age, _ in ticks[500:]]
    assert clock.locked and max(abs(a - GUARD) for a in ages) < 5e-6


def test_it_relocks_after_a_phase_jump_without_a_burst():
    ticks, clock = run(Stream(10.0002), 3000, jump_at=1000, jump_s=0.45e-3)
    after = [age for _, age, _ in ticks[1200:]]
    assert clock.locked and max(abs(a - GUARD) for a in after) < 2e-6  # caught again within 200 ticks
    periods = [b[0] - a[0] for a, b in zip(ticks, ticks[1:])]
    assert min(periods) >= 0.95 * T - 1e-12 and max(periods) <= 1.05 * T + 1e-12  # never two ticks in one


def test_any_period_stays_within_five_percent():
    for phase in (0.0, 0.3e-3, 0.6e-3):
        ticks, _ = run(Stream(10.0 + phase, drift_ppm=-300.0), 2000)
        periods = [b[0] - a[0] for a, b in zip(ticks, ticks[1:])]
        assert min(periods) >= 0.95 * T - 1e-12 and max(periods) <= 1.05 * T + 1e-12


def test_jittery_estimates_fall_back_to_a_fixed_period():
    ticks, clock = run(Stream(10.0003, jitter_s=0.45e-3, seed=3), 3000)
    assert not clock.locked
    later = [d for d, _, _ in ticks[1500:]]
    periods = [b - a for a, b in zip(later, later[1:])]
    assert max(abs(p - T) for p in periods) < 1e-9  # the phase is held: a fixed period


class LateStream(Stream):
    """A locked stream whose last estimate comes ``late_s`` after its time in the periods ``late``."""

    def __init__(self, phase_s, late: dict[int, float]):
        super().__init__(phase_s)
        self.late = late

    def newest(self):
        n = math.floor((self.now - self.phase) / self.period)
        while self.phase + n * self.period + self.late.get(n, 0.0) > self.now:  # not here yet: the one before
            n -= 1
        return self.phase + n * self.period + self.late.get(n, 0.0), n

    def fresh(self):
        return self.newest()[1] != self.seen


def test_a_late_estimate_is_waited_for_up_to_max_wait_and_the_wait_is_not_lateness():
    phase = 10.0003
    late = {n: 120e-6 for n in range(600, 700, 10)}  # ten estimates 120 us late
    late.update({n: 400e-6 for n in range(800, 850, 10)})  # five later than the wait allows
    stream = LateStream(phase, late)
    stream.now = phase + 0.5e-3  # estimate 0 has come
    step = 5e-6  # each poll of the spin takes 5 us

    def poll():
        stream.now += step

    clock = PhaseLockedClock(T, stream.arrival, guard_s=GUARD, monotonic=lambda: stream.now, poll=poll,
                             sleep=lambda until: setattr(stream, "now", max(stream.now, until)),
                             fresh=stream.fresh, max_wait_s=200e-6)
    clock.start()
    tick, used = 0, {}
    while tick < 900:
        clock.wait(tick)
        newest, n = stream.newest()
        used[n] = (stream.now - newest, clock.lateness(tick, stream.now))  # the data's age when computing on it
        stream.now += 40e-6
        tick, _ = clock.advance(tick, stream.now)
    assert clock.locked and clock.waits == 15
    for n in range(600, 700, 10):  # waited for: computed on within a poll of its arrival, no lateness
        age, lateness = used[n]
        assert 0 <= age <= step + 1e-9 and abs(lateness) < 1e-9
    for n in range(800, 850, 10):  # gave up after 200 us: the tick ran on the estimate before
        assert n not in used or used[n][0] > 100e-6
        assert used[n - 1][0] == pytest.approx(T + 200e-6 + GUARD, abs=2 * step)
