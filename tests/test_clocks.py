"""The tick clocks and periodic chores on a fake timeline: exact deadlines, skips and counts."""

import pytest

from omr_rt.errors import ControlFault
from omr_rt.realtime.clocks import LAST_POLL_S, Every, LockstepClock, RealtimeClock

PERIOD = 0.001
ORIGIN = 100.0  # the fake monotonic clock at start() [s]


class FakeTime:
    """A monotonic clock that moves only when told to, or by ``step`` at every reading; ``sleep_until``
    wakes exactly at its deadline (a perfect sleep)."""

    def __init__(self, now=ORIGIN, step=0.0, max_readings=100_000):
        self.now, self.step = now, step
        self.sleeps = []
        self.readings, self.max_readings = 0, max_readings

    def monotonic(self):
        self.readings += 1
        # a clock that never moves makes a wrong spin loop for ever: fail it instead
        assert self.readings <= self.max_readings, "the clock was read too often: a spin that does not end"
        now = self.now
        self.now += self.step
        return now

    def sleep_until(self, deadline):
        self.sleeps.append(deadline)
        self.now = max(self.now, deadline)


def realtime(time, period=PERIOD, **kw):
    clock = RealtimeClock(period, monotonic=time.monotonic, sleep=time.sleep_until, **kw)
    clock.start()
    return clock


# -- RealtimeClock ----------------------------------------------------------------------------------------

def test_deadlines_are_absolute_from_start():
    time = FakeTime()
    clock = realtime(time)
    assert clock.origin == ORIGIN
    assert [clock.deadline(k) for k in (0, 1, 1000)] == [ORIGIN, ORIGIN + PERIOD, ORIGIN + 1.0]
    assert clock.time_of(250) == pytest.approx(0.25, abs=1e-15)
    assert clock.lateness(3, ORIGIN + 0.0035) == pytest.approx(0.0005, abs=1e-12)
    assert clock.lateness(3, ORIGIN + 0.0025) == pytest.approx(-0.0005, abs=1e-12)


def test_wait_sleeps_to_the_deadline_and_not_past_it():
    time = FakeTime()
    clock = realtime(time)
    for tick in range(5):
        assert clock.wait(tick) is True
        assert time.now == clock.deadline(tick)
    assert time.sleeps == [clock.deadline(k) for k in range(5)]


def test_wait_returns_false_on_a_stop_request():
    time = FakeTime()
    clock = realtime(time, stop=lambda: True)
    assert clock.wait(0) is False


def test_spin_polls_until_the_last_poll_before_the_deadline():
    """Sleep to 200 us before the deadline, then spin; the fake clock moves 7 us per reading.
    Polls while more than 30 us remain: at 200, 193, ..., 32 us before it (25 polls), none at 25,
    18, 11 and 4 us; the spin ends at the first reading past the deadline."""
    time = FakeTime(step=7e-6)
    polls = []
    clock = realtime(time, spin_s=200e-6, poll=lambda: polls.append(clock.deadline(1) - time.now))
    assert clock.wait(1) is True
    assert time.sleeps == [pytest.approx(clock.deadline(1) - 200e-6, abs=1e-12)]
    assert len(polls) == 25
    assert min(polls) > LAST_POLL_S - 7e-6  # each poll is recorded one reading (7 us) after its test
    assert time.now >= clock.deadline(1)


def test_the_last_poll_is_more_than_last_poll_s_before_the_deadline():
    """Exact binary arithmetic: a 60 us period, readings 30 us apart from the deadline minus 60 us.
    At 60 us before it a poll; at exactly LAST_POLL_S (30 us) before it none; at the deadline the
    spin ends."""
    time = FakeTime(now=0.0)
    polls = []
    clock = RealtimeClock(2 * LAST_POLL_S, spin_s=2 * LAST_POLL_S, poll=lambda: polls.append(time.now),
                          monotonic=time.monotonic, sleep=time.sleep_until)
    clock.start()  # reading 1: origin 0
    time.step = LAST_POLL_S
    assert clock.wait(1) is True
    assert len(polls) == 1 and time.readings == 4  # start, 60 us left (poll), 30 us left, the deadline


def test_no_poll_and_no_spin_without_spin_time():
    time = FakeTime(step=7e-6)
    polls = []
    clock = realtime(time, poll=lambda: polls.append(1))
    clock.wait(3)
    assert polls == [] and time.sleeps == [pytest.approx(clock.deadline(3), abs=1e-12)]


@pytest.mark.parametrize("tick, work_s, expected", [
    (0, 0.0004, (1, 0)),  # inside its period
    (7, 0.0009, (8, 0)),  # just inside
    (5, 0.0012, (7, 1)),  # past tick 6's deadline by 0.2 ms: tick 6 is skipped, not run late
    (5, 0.0035, (9, 3)),  # 3.5 periods: ticks 6, 7, 8 skipped
    (2, 0.0999, (102, 99)),  # a 100 ms stall
])
def test_advance_skips_exactly_the_ticks_whose_deadlines_passed(tick, work_s, expected):
    time = FakeTime()
    clock = realtime(time)
    done = clock.deadline(tick) + work_s
    next_tick, missed = clock.advance(tick, done)
    assert (next_tick, missed) == expected
    assert clock.deadline(next_tick) > done  # the next deadline is ahead: no tick runs late
    assert clock.deadline(next_tick - 1) <= done or next_tick == tick + 1


def test_a_tick_ending_at_its_own_deadline_never_repeats():
    """Zero work: done is the tick's deadline, which the division may put a hair before the tick
    (origin + k period - origin is not k period in floats). The next tick is still k + 1."""
    clock = realtime(FakeTime())
    rounded_down = [k for k in range(20_000) if int((clock.deadline(k) - ORIGIN) / PERIOD) < k]
    assert len(rounded_down) > 1000  # the case is common, not contrived
    assert all(clock.advance(k, clock.deadline(k)) == (k + 1, 0) for k in range(20_000))


def test_advance_counts_from_the_tick_not_from_start():
    """A tick that itself woke late (the previous one overran into its period) skips nothing more
    when it ends inside the period it woke in."""
    clock = realtime(FakeTime())
    assert clock.advance(10, clock.deadline(10) + 0.00095) == (11, 0)
    assert clock.advance(10, clock.deadline(13) + 0.00001) == (14, 3)


# -- LockstepClock -----------------------------------------------------------------------------------------

class Answers:
    """The other side of lockstep: answers after ``after`` pumps; each pump waits out its timeout."""

    def __init__(self, time, after):
        self.time, self.after = time, after
        self.pumps = []

    def ready(self):
        return len(self.pumps) >= self.after

    def pump(self, timeout):
        assert timeout > 0, "a pump of no time is a busy poll"
        assert len(self.pumps) < 10_000, "pumped for ever: the timeout never came"
        self.pumps.append(timeout)
        self.time.now += timeout


def test_lockstep_ticks_when_the_other_side_answers_and_stands_for_simulated_time():
    time = FakeTime()
    answers = Answers(time, after=2)
    clock = LockstepClock(PERIOD, answers.ready, answers.pump, timeout_s=1.0, monotonic=time.monotonic)
    clock.start()
    assert clock.wait(42) is True
    assert answers.pumps == [0.1, 0.1]  # the 1 s timeout is far: pumps of 0.1 s at most
    assert clock.sim_time == pytest.approx(0.042, abs=1e-15) and clock.time_of(42) == clock.sim_time
    assert clock.lateness(42, 1e9) == 0.0
    assert clock.advance(42, 1e9) == (43, 0)  # no wall-clock deadline: never a skip
    clock.start()
    assert clock.sim_time == 0.0


def test_lockstep_timeout_is_a_fault_after_timeout_s_of_wall_time():
    time = FakeTime(now=0.0)
    answers = Answers(time, after=10**9)
    clock = LockstepClock(PERIOD, answers.ready, answers.pump, timeout_s=0.25,
                          timeout_message="lockstep: no encoder estimates for 0.2 s", monotonic=time.monotonic)
    with pytest.raises(ControlFault, match=r"^lockstep: no encoder estimates for 0\.2 s$"):
        clock.wait(0)
    assert answers.pumps[:2] == [0.1, 0.1] and answers.pumps[2] == pytest.approx(0.05, abs=1e-12)
    assert len(answers.pumps) == 3 and time.now == pytest.approx(0.25, abs=1e-12)


def test_lockstep_timeout_has_a_default_message():
    time = FakeTime(now=0.0)
    answers = Answers(time, after=10**9)
    clock = LockstepClock(PERIOD, answers.ready, answers.pump, timeout_s=0.5, monotonic=time.monotonic)
    with pytest.raises(ControlFault, match="^lockstep: no answer$"):
        clock.wait(7)
    assert max(answers.pumps) == 0.1 and sum(answers.pumps) == pytest.approx(0.5, abs=1e-12)


def test_lockstep_time_stands_at_zero_until_the_first_tick():
    """The hardware component stamps what it sees with ``sim_time`` from the start, before the
    control phase's first wait."""
    answers = Answers(FakeTime(), after=0)
    clock = LockstepClock(PERIOD, ready=answers.ready, pump=answers.pump)
    assert clock.sim_time == 0.0
    assert clock.wait(5) is True and answers.pumps == []  # answered already: no pump
    assert clock.sim_time == pytest.approx(0.005, abs=1e-15)


def test_lockstep_without_timeout_waits_and_a_stop_ends_the_wait():
    time = FakeTime()
    answers = Answers(time, after=10**9)
    stops = iter([False] * 50 + [True])
    clock = LockstepClock(PERIOD, answers.ready, answers.pump, timeout_s=None, monotonic=time.monotonic,
                          stop=lambda: next(stops))
    assert clock.wait(0) is False
    assert answers.pumps == [0.1] * 50  # 5 s of fake time: no timeout without timeout_s


def test_lockstep_stop_after_the_answer_is_still_a_stop():
    time = FakeTime()
    answers = Answers(time, after=0)
    clock = LockstepClock(PERIOD, answers.ready, answers.pump, monotonic=time.monotonic, stop=lambda: True)
    assert clock.wait(0) is False and answers.pumps == []


# -- Every --------------------------------------------------------------------------------------------------

def test_every_is_due_first_then_once_per_interval_after_the_last_time_it_was():
    chore = Every(0.1)
    assert chore.due(5.0) is True
    assert [chore.due(t) for t in (5.0, 5.05, 5.0999)] == [False, False, False]
    assert chore.due(5.1) is True  # due at the interval, not after it
    assert chore.due(5.15) is False
    assert chore.due(9.0) is True  # a long gap: due once, no burst of the ones it missed
    assert [chore.due(t) for t in (9.0, 9.01, 9.09)] == [False, False, False]
    assert chore.due(9.1) is True  # counted from the last time it was due


def test_every_with_interval_zero_is_never_due():
    chore = Every(0.0)
    assert not any(chore.due(t * 0.5) for t in range(100))


@pytest.mark.parametrize("interval, tick, ticks, expected", [
    (0.1, 0.003, 3334, 99),  # due every ceil(0.1 / 0.003) = 34 ticks: ticks 0, 34, ..., 3332
    (0.25, 0.001 * 7 / 3, 4286, 40),  # every ceil(0.25 / 0.00233) = 108 ticks: 0, 108, ..., 4212
    (5.0, 0.001, 60_000, 12),  # the status line: every 5000 ticks of 1 ms over 60 s
])
def test_every_counts_exactly_over_a_fake_timeline(interval, tick, ticks, expected):
    chore = Every(interval)
    due = [k for k in range(ticks) if chore.due(1000.0 + k * tick)]
    assert len(due) == expected
    gaps = {b - a for a, b in zip(due, due[1:])}
    assert len(gaps) == 1 and gaps.pop() * tick >= interval
