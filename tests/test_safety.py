"""The safety monitor on plain numbers: each check fires at its limit, and not before."""

import math
import re

import pytest

from omr_rt import config as config_mod
from omr_rt.canbus.cansimple import AxisState
from omr_rt.daemon.hardware import AxisFeedback
from omr_rt.daemon.safety import SafetyMonitor
from omr_rt.errors import ControlFault

PERIOD = 0.001
T0 = 100.0  # the monotonic clock's reading at the first tick [s]


def monitor(age=0.1, heartbeat=0.3, inconsistent=20, loss=0.5, per_tick=3.0, check_ages=True):
    return SafetyMonitor(age, heartbeat, inconsistent, loss, PERIOD, per_tick, check_ages=check_ages)


class Boards:
    """Three axes as the hardware component keeps them: armed, fresh at ``now``."""

    def __init__(self, now=T0):
        self.axes = tuple(AxisFeedback(n, encoder_time=now, heartbeat_time=now,
                                       axis_state=AxisState.CLOSED_LOOP_CONTROL) for n in (0, 1, 2))

    def estimates(self, now, nodes=(0, 1, 2)):
        for n in nodes:
            self.axes[n].encoder_time = now
            self.axes[n].encoder_count += 1

    def heartbeats(self, now, nodes=(0, 1, 2)):
        for n in nodes:
            self.axes[n].heartbeat_time = now


def tick_time(k):
    return T0 + k * PERIOD


def test_healthy_boards_pass_for_ever_with_no_stale_tick_and_no_loss():
    m, boards = monitor(), Boards()
    for k in range(3000):
        now = tick_time(k)
        boards.estimates(now)
        if k % 100 == 0:
            boards.heartbeats(now)
        m.check(boards.axes, now)
    assert m.stale_ticks == 0 and m.loss == 0.0


# -- data age --------------------------------------------------------------------------------------

@pytest.mark.parametrize("node", [0, 1, 2])
def test_encoder_data_older_than_the_limit_is_a_fault(node):
    m, boards = monitor(age=0.1), Boards()
    boards.axes[node].encoder_time = T0 - 0.1 + 1e-6  # just inside the limit
    m.check(boards.axes, T0)
    boards.axes[node].encoder_time = T0 - 0.1 - 1e-4
    with pytest.raises(ControlFault, match=rf"^encoder data of node {node} is 100\.1 ms old \(limit 100\.0 ms\)$"):
        m.check(boards.axes, T0)


def test_a_node_that_falls_silent_faults_on_the_first_tick_past_the_age_limit():
    m, boards = monitor(age=0.05, heartbeat=10.0, loss=1.0), Boards()
    last = None
    with pytest.raises(ControlFault, match=r"^encoder data of node 2 is 50\.5 ms old") as fault:
        for k in range(1000):
            now = tick_time(k) + 0.0005  # between two board periods: no tie with the limit
            boards.estimates(now - 0.0005, nodes=(0, 1) if k >= 10 else (0, 1, 2))
            last = k
            m.check(boards.axes, now)
    assert "50.5 ms" in str(fault.value)
    assert last == 59  # node 2's last estimate was at tick 9: 50.5 ms old at tick 59, 49.5 ms at tick 58


# -- heartbeats, axis errors, closed loop ----------------------------------------------------------

@pytest.mark.parametrize("node", [0, 1, 2])
def test_an_axis_error_in_a_heartbeat_is_a_fault(node):
    m, boards = monitor(), Boards()
    boards.axes[node].axis_error = 0x200
    with pytest.raises(ControlFault, match=rf"^node {node} reports axis error DC_BUS_UNDER_VOLTAGE \(0x00000200\)$"):
        m.check(boards.axes, T0)


@pytest.mark.parametrize("state, name", [(AxisState.IDLE, "IDLE"), (AxisState.UNDEFINED, "UNDEFINED"),
                                         (AxisState.FULL_CALIBRATION_SEQUENCE, "FULL_CALIBRATION_SEQUENCE")])
def test_a_quiet_drop_out_of_closed_loop_with_no_error_code_is_a_fault(state, name):
    m, boards = monitor(), Boards()
    m.check(boards.axes, T0)
    boards.axes[1].axis_state = state  # a disarm with axis_error still 0
    assert boards.axes[1].axis_error == 0
    with pytest.raises(ControlFault, match=rf"^node 1 left closed loop \(axis state {name}\)$"):
        m.check(boards.axes, T0 + PERIOD)


def test_heartbeat_loss_while_estimates_still_arrive_is_a_fault_at_the_timeout():
    """Node 1's heartbeat task stops at T0; its encoder estimates keep coming every tick.
    With a 0.3 s timeout the fault comes on the first tick more than 300 ms after T0."""
    m, boards = monitor(heartbeat=0.3), Boards()
    ticks = 0
    with pytest.raises(ControlFault, match=r"^no heartbeat from node 1 for 300 ms$"):
        for k in range(2000):
            now = tick_time(k) + 0.0003  # off the tick grid: no tie with the timeout
            boards.estimates(now)
            if k % 100 == 0:
                boards.heartbeats(now, nodes=(0, 2))
            ticks += 1
            m.check(boards.axes, now)
    assert ticks == 301  # ticks 0..300: at tick 299 the heartbeat is 299.3 ms old, at 300 300.3 ms
    assert m.stale_ticks == 0 and m.loss == 0.0  # the estimates were all there


def test_exactly_at_a_limit_is_no_fault():
    """Binary-exact numbers, so that the differences are exactly the limits: "older than" the age
    and heartbeat limits, "more than" the loss limit."""
    m = SafetyMonitor(0.125, 0.25, 20, 0.5, period_s=0.5, estimates_per_tick=3.0)
    boards = Boards(now=0.875)
    boards.heartbeats(0.75)
    m.check(boards.axes, 1.0)  # estimates 0.125 s old, heartbeats 0.25 s old
    m.check(boards.axes, 1.0)  # no new estimate: loss (1 - 0 / 3 - 0) x 0.5 = 0.5, the limit
    assert m.loss == 0.5 and m.stale_ticks == 1
    with pytest.raises(ControlFault, match=r"^encoder loss 75% of estimates over the last second \(limit 50%\)$"):
        m.check(boards.axes, 1.0)  # 0.5 + (1 - 0.5) x 0.5 = 0.75
    boards.axes[2].encoder_time = 0.875 - 2 ** -20
    with pytest.raises(ControlFault, match="^encoder data of node 2"):
        SafetyMonitor(0.125, 0.25, 20, 0.5, 0.5, 3.0).check(boards.axes, 1.0)
    boards.axes[2].encoder_time, boards.axes[1].heartbeat_time = 0.875, 0.75 - 2 ** -20
    with pytest.raises(ControlFault, match="^no heartbeat from node 1"):
        SafetyMonitor(0.125, 0.25, 20, 0.5, 0.5, 3.0).check(boards.axes, 1.0)


def test_ages_are_checked_unless_told_otherwise():
    m = SafetyMonitor(0.1, 0.3, 20, 0.5, PERIOD, 3.0)
    assert m.check_ages is True
    with pytest.raises(ControlFault, match="^encoder data of node 0 is 200.0 ms old"):
        m.check(Boards(now=T0 - 0.2).axes, T0)


def test_heartbeat_just_inside_the_timeout_passes():
    m, boards = monitor(heartbeat=0.3), Boards()
    boards.axes[0].heartbeat_time = T0 - 0.3 + 1e-6
    m.check(boards.axes, T0)


def test_the_first_failing_check_names_the_fault():
    """Age, then axis error, then closed loop, then heartbeat: the message names the first."""
    m, boards = monitor(), Boards()
    axis = boards.axes[0]
    axis.heartbeat_time, axis.axis_state, axis.axis_error, axis.encoder_time = T0 - 1, AxisState.IDLE, 1, T0 - 1
    for expected, repair in (("encoder data of node 0", lambda: setattr(axis, "encoder_time", T0)),
                             ("node 0 reports axis error", lambda: setattr(axis, "axis_error", 0)),
                             ("node 0 left closed loop", lambda: setattr(axis, "axis_state",
                                                                           AxisState.CLOSED_LOOP_CONTROL)),
                             ("no heartbeat from node 0 for 1000 ms", lambda: setattr(axis, "heartbeat_time", T0))):
        with pytest.raises(ControlFault, match=f"^{expected}"):
            m.check(boards.axes, T0)
        repair()
    m.check(boards.axes, T0)


# -- inconsistent estimates ---------------------------------------------------------------------------

INCONSISTENT_MESSAGE = (r"^inconsistent encoder data on node 2: more than 20 estimates in 1 s did not fit its motion "
                        r"\(a second board with this node id, or a corrupt link\)$")


def test_21_inconsistent_estimates_within_a_second_is_a_fault():
    m, boards = monitor(inconsistent=20), Boards()
    times = boards.axes[2].inconsistent_times
    times.extend(T0 - 0.999 + 0.04 * i for i in range(20))  # 20 within the last 0.999 s
    m.check(boards.axes, T0)
    times.append(T0)  # the 21st, 0.999 s after the first
    with pytest.raises(ControlFault, match=INCONSISTENT_MESSAGE):
        m.check(boards.axes, T0)


def test_21_inconsistent_estimates_spread_over_more_than_a_second_pass():
    m, boards = monitor(inconsistent=20), Boards()
    boards.axes[2].inconsistent_times.extend(T0 - 1.001 + 1.001 * i / 20 for i in range(21))
    m.check(boards.axes, T0)


@pytest.mark.parametrize("spacing, faults_at", [(0.049, 0.98), (0.051, None)])
def test_a_steady_stream_faults_above_20_per_second_only(spacing, faults_at):
    """Rejections every 49 ms (20.4 per second) fault once 21 fit in a second: the 21st, at
    20 x 49 ms = 0.98 s; every 51 ms (19.6 per second) never, over 5 s of 1 kHz ticks."""
    m, boards = monitor(inconsistent=20, loss=1.0), Boards()
    times = boards.axes[2].inconsistent_times
    next_rejection, faulted = 0.0, None
    for k in range(5000):
        t = k * PERIOD
        boards.estimates(T0 + t)
        if k % 100 == 0:
            boards.heartbeats(T0 + t)
        if t >= next_rejection - 1e-9:
            times.append(T0 + t)
            next_rejection += spacing
        try:
            m.check(boards.axes, T0 + t)
        except ControlFault as exc:
            assert "inconsistent encoder data on node 2" in str(exc)
            faulted = t
            break
    assert faulted == (None if faults_at is None else pytest.approx(faults_at, abs=1e-9))


# -- estimates lost over about a second ----------------------------------------------------------------

def run_ticks(m, boards, ticks, nodes_of_tick, age_ok=True):
    """Check ``ticks`` ticks; ``nodes_of_tick(k)``: the nodes with a new estimate at tick k.
    Returns the number of checks that passed before a fault (or ``ticks``)."""
    for k in range(ticks):
        now = tick_time(k)
        boards.estimates(now, nodes_of_tick(k))
        if age_ok:  # the age limit is not under test here: keep the data young
            for axis in boards.axes:
                axis.encoder_time = now
        if k % 100 == 0:
            boards.heartbeats(now)
        try:
            m.check(boards.axes, now)
        except ControlFault as exc:
            assert re.match(r"^encoder loss \d+% of estimates over the last second \(limit 50%\)$", str(exc)), exc
            return k
    return ticks


def test_all_estimates_lost_faults_when_the_one_second_average_passes_the_limit():
    """loss after n silent ticks: 1 - (1 - period)^n with a 1 s time constant; above 0.5 from
    n = 693 on (0.999^692 = 0.5004, 0.999^693 = 0.4999). The first check only counts."""
    m, boards = monitor(loss=0.5), Boards()
    assert run_ticks(m, boards, 2000, lambda k: ()) == 693
    assert m.loss == pytest.approx(1 - 0.999 ** 693, abs=1e-12)
    assert m.stale_ticks == 693


def test_two_of_three_nodes_lost_faults_later():
    """loss -> 2/3: (2/3)(1 - 0.999^n) > 0.5 from n = 1386 on (0.999^1385 = 0.25015)."""
    m, boards = monitor(loss=0.5), Boards()
    assert run_ticks(m, boards, 5000, lambda k: (0,)) == 1386


def test_one_of_three_nodes_lost_rides_through_and_counts_stale_ticks():
    m, boards = monitor(loss=0.5), Boards()
    assert run_ticks(m, boards, 5000, lambda k: (0, 1)) == 5000
    assert m.loss == pytest.approx((1 / 3) * (1 - 0.999 ** 4999), abs=1e-9)  # 0.3311
    assert m.stale_ticks == 4999  # every tick but the first, which only counts


def test_late_estimates_make_up_for_their_tick():
    """Every other tick brings none and the next two of each node: no loss over a second."""
    m, boards = monitor(loss=0.5), Boards()

    def nodes(k):
        return () if k % 2 else (0, 1, 2)

    def double(k):
        boards.estimates(tick_time(k), nodes(k))  # a second estimate of each node on the even ticks
        return nodes(k)

    assert run_ticks(m, boards, 4000, double) == 4000
    assert 0.0 <= m.loss <= 0.001 + 1e-12  # at most one silent tick's worth (period / 1 s)
    assert m.stale_ticks == 2000  # the odd ticks


def test_a_board_sending_at_half_the_rate_is_no_loss():
    """Boards at 500 Hz, loop at 1 kHz: 1.5 estimates due per tick."""
    m, boards = monitor(loss=0.5, per_tick=1.5), Boards()
    assert run_ticks(m, boards, 3000, lambda k: (0, 1, 2) if k % 2 == 0 else ()) == 3000
    assert m.loss <= 0.001 + 1e-12 and m.stale_ticks == 1500


@pytest.mark.parametrize("period", [10, 7, 3])
def test_stale_ticks_count_ticks_where_any_node_had_nothing_new(period):
    """Node 0 misses every ``period``-th tick and node 2 too on every other of those: a tick
    counts once however many nodes miss it."""
    m, boards = monitor(loss=1.0), Boards()

    def nodes(k):
        if k % period:
            return (0, 1, 2)
        return (1,) if k % (2 * period) == 0 else (1, 2)

    run_ticks(m, boards, 1000, nodes)
    assert m.stale_ticks == len([k for k in range(1, 1000) if k % period == 0])


# -- lockstep: no wall-clock ages -------------------------------------------------------------------------

def test_lockstep_turns_the_age_checks_off_and_no_more():
    m, boards = monitor(check_ages=False), Boards(now=-math.inf)  # never an estimate nor a heartbeat in time
    for k in range(2000):
        m.check(boards.axes, tick_time(k))  # no new estimate either: that is the lockstep clock's timeout
    assert m.stale_ticks == 0 and m.loss == 0.0
    boards.axes[0].axis_error = 0x1
    with pytest.raises(ControlFault, match=r"^node 0 reports axis error INITIALIZING \(0x00000001\)$"):
        m.check(boards.axes, T0)
    boards.axes[0].axis_error, boards.axes[0].axis_state = 0, AxisState.IDLE
    with pytest.raises(ControlFault, match=r"^node 0 left closed loop \(axis state IDLE\)$"):
        m.check(boards.axes, T0)
    boards.axes[0].axis_state = AxisState.CLOSED_LOOP_CONTROL
    boards.axes[1].inconsistent_times.extend([T0] * 21)
    with pytest.raises(ControlFault, match="^inconsistent encoder data on node 1"):
        m.check(boards.axes, T0)


# -- from the configuration ----------------------------------------------------------------------------------

def test_from_config_takes_the_daemon_limits_and_the_boards_rate():
    cfg = config_mod.from_dict({"daemon": {"max_encoder_age_s": 0.05, "heartbeat_timeout_s": 0.4,
                                           "max_inconsistent_per_s": 7, "max_encoder_loss": 0.25,
                                           "rate_hz": 500.0},
                                "boards": {"encoder_period_s": 0.004}})
    m = SafetyMonitor.from_config(cfg, lockstep=False)
    assert (m.max_encoder_age_s, m.heartbeat_timeout_s, m.max_inconsistent_per_s, m.max_encoder_loss) == \
        (0.05, 0.4, 7, 0.25)
    assert m.period_s == 0.002 and m.estimates_per_tick == 1.5  # 3 boards, 2 ms ticks, 4 ms apart
    assert m.check_ages is True and SafetyMonitor.from_config(cfg, lockstep=True).check_ages is False
    silent = config_mod.from_dict({"boards": {"encoder_period_s": 0.0}})  # no period: one per tick
    assert SafetyMonitor.from_config(silent, lockstep=False).estimates_per_tick == 3.0
