"""The reference from commands: condition (14) and continuity for any command sequence (hypothesis),
and what each source does, sampled at 1 kHz as the daemon samples it."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from omr_rt.control.motion import Motion
from omr_rt.control.shaper import Shaper, ShapingLimits
from omr_rt.control.trajectories import Circle, Daisy, Placed, Reference

DT = 1e-3
LOWER, UPPER = (-0.1875, -0.1875, -0.3375), (0.2375, 0.2375, 0.2875)  # the paper's bounds shrunk by Delta
COMMANDS = ShapingLimits(LOWER, UPPER, (0.5, 0.5, 1.0), (5.0, 5.0, 10.0))
STOPPING = ShapingLimits(LOWER, UPPER, (0.5, 0.5, 1.0), (5.0, 5.0, 10.0))


def motion():
    return Motion(DT, COMMANDS, STOPPING)


def run(m, t0, seconds):
    """Samples at every tick from t0 for ``seconds``: [(t, reference)]."""
    n = int(round(seconds / DT))
    return [(round(t0 + k * DT, 9), m.sample(t0 + k * DT)) for k in range(1, n + 1)]


def check_continuous_and_inside(samples, limits=COMMANDS, jumps_allowed=0):
    jumps = 0
    for (_, a), (_, b) in zip(samples, samples[1:]):
        assert limits.contains(b.qdot, 1e-9), b.qdot
        for i in range(3):
            # within one tick, what the velocity and acceleration at its ends and the jerk limit allow
            acceleration = max(abs(a.qddot[i]), abs(b.qddot[i]))
            assert abs(b.q[i] - a.q[i]) <= DT * max(abs(a.qdot[i]), abs(b.qdot[i])) + DT ** 2 * acceleration / 2 \
                + limits.jerk[i] * DT ** 3 / 6 + 1e-12
            assert abs(b.qdot[i] - a.qdot[i]) <= DT * acceleration + limits.jerk[i] * DT ** 2 / 2 + 1e-12
            if abs(b.qddot[i] - a.qddot[i]) > DT * limits.jerk[i] + 1e-9:
                jumps += 1
    assert jumps <= jumps_allowed


far = st.floats(-50.0, 50.0)
command = st.one_of(
    st.tuples(st.just("velocity"), st.tuples(far, far, far), st.booleans(), st.floats(0.0, 0.3)),
    st.tuples(st.just("goal"), st.tuples(far, far, far), st.booleans()),
    st.tuples(st.just("stop")), st.tuples(st.just("hold")),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(command, st.integers(1, 300)), min_size=1, max_size=12))
def test_any_command_sequence_keeps_condition_14_and_continuity(sequence):
    """Velocities far outside the bounds, goals far away, reversals after a tick, deadman timeouts."""
    m, t, samples = motion(), 0.0, [(0.0, motion().sample(0.0))]
    for cmd, ticks in sequence:
        if cmd[0] == "velocity":
            m.velocity(cmd[1], cmd[3], body_frame=cmd[2])
        elif cmd[0] == "goal":
            m.goal(cmd[1], relative=cmd[2])
        elif cmd[0] == "stop":
            m.stop()
        else:
            m.hold()
        samples += run(m, t, ticks * DT)
        t += ticks * DT
    check_continuous_and_inside(samples)


def test_a_velocity_far_beyond_the_bound_is_followed_at_the_bound():
    m = motion()
    assert m.velocity((5.0, -5.0, 0.0), 10.0) == (0.2375, -0.1875, 0.0)
    samples = run(m, 0.0, 3.0)
    check_continuous_and_inside(samples)
    assert samples[-1][1].qdot == pytest.approx((0.2375, -0.1875, 0.0))


def test_the_deadman_stops_within_the_timeout_and_the_deceleration():
    m = motion()
    m.velocity((0.2, 0.0, 0.2), 0.5)
    samples = run(m, 0.0, 2.0)
    check_continuous_and_inside(samples)
    moving = [t for t, r in samples if any(abs(v) > 1e-9 for v in r.qdot)]
    # 0.5 s valid, then 0.2 m/s at 0.5 m/s^2 (0.4 s) plus the jerk ramp (0.1 s)
    assert 0.5 < moving[-1] <= 0.5 + 0.4 + 0.1 + 0.02
    assert m.source == "hold"


def test_renewing_a_velocity_keeps_it():
    m, t = motion(), 0.0
    for _ in range(40):  # 20 Hz for 2 s, each valid 0.5 s
        m.velocity((0.1, 0.0, 0.0), 0.5)
        run(m, t, 0.05)
        t += 0.05
    assert m.sample(t).qdot == pytest.approx((0.1, 0.0, 0.0))


def test_a_body_frame_velocity_follows_the_heading():
    m = motion()
    m.goal((0.0, 0.0, math.pi / 2))
    run(m, 0.0, 10.0)
    assert m.source == "hold"
    assert m.velocity((0.1, 0.0, 0.0), 5.0, body_frame=True) == pytest.approx((0.0, 0.1, 0.0), abs=1e-9)


def test_a_goal_is_reached_and_held():
    m = motion()
    m.goal((1.0, 0.5, -0.5))
    samples = run(m, 0.0, 12.0)
    check_continuous_and_inside(samples)
    assert m.source == "hold" and samples[-1][1].q == pytest.approx((1.0, 0.5, -0.5), abs=1e-9)


def test_a_relative_goal_is_taken_in_the_body_frame():
    m = motion()
    m.goal((0.0, 0.0, math.pi / 2))
    run(m, 0.0, 10.0)
    assert m.goal((0.5, 0.0, 0.0), relative=True) == pytest.approx((0.0, 0.5, math.pi / 2))


def test_a_timed_path_reaches_each_waypoint_no_earlier_than_its_time():
    m = motion()
    m.path([(2.0, 0.1, 0.0, 0.0), (6.0, 0.1, 0.1, 0.0)], timed=True)
    samples = run(m, 0.0, 12.0)
    check_continuous_and_inside(samples)
    at = dict(samples)
    assert at[1.9].q[0] < 0.1 - 1e-5 and at[2.002].q[0] == pytest.approx(0.1, abs=1e-9)  # no earlier than 2 s
    assert at[5.9].q[1] < 0.1 - 1e-5 and at[6.002].q[1] == pytest.approx(0.1, abs=1e-9)
    assert m.source == "hold" and samples[-1][1].q == pytest.approx((0.1, 0.1, 0.0), abs=1e-9)


def test_a_trajectory_is_entered_by_a_shaped_approach_then_runs_on_its_clock():
    daisy = Daisy(1.0, 0.7, 0.2, 5, 2 * math.pi / 25.0, (0.5, 0.5))
    m = motion()
    m.follow(daisy, 5.0, approach=True)
    samples = run(m, 0.0, 15.0)
    check_continuous_and_inside(samples)  # no jump: the approach lands on the daisy's first state
    start = m.trajectory_start
    assert 0.5 < start < 10.0
    for t, r in samples:
        if start + DT <= t <= start + 5.0:
            assert r.q == pytest.approx(daisy.sample(t - start).q, abs=1e-9)
    assert m.trajectory_done and m.source == "hold"  # stopped to rest after its 5 s


def test_without_approach_the_trajectory_starts_at_once():
    circle = Placed(Circle(0.3, 2 * math.pi / 25.0, (0.5, 0.5), 0.5), (0.0, 0.0, 0.0))
    m = motion()
    m.follow(circle, 10.0, approach=False)
    assert m.sample(DT).q == pytest.approx(circle.sample(DT).q)


def test_reframe_moves_the_held_reference_with_the_odometry_frame():
    m = motion()
    m.goal((1.0, 0.0, 0.0))
    run(m, 0.0, 10.0)
    m.reframe((1.0, 0.0, 0.0), (0.0, 2.0, math.pi / 2))
    assert m.state.q == pytest.approx((0.0, 2.0, math.pi / 2)) and m.source == "hold"


inside = st.tuples(*(st.floats(lo, hi) for lo, hi in zip(LOWER, UPPER)))
accelerations = st.tuples(*(st.floats(-2.0, 2.0) for _ in range(3)))


@settings(max_examples=150, deadline=None)
@given(inside, accelerations)
def test_a_stop_from_any_state_inside_condition_14_stays_inside_and_rests(velocity, acceleration):
    """The state of an analytic trajectory at a switch: any velocity inside the interval, any
    acceleration (above the stop's limit too)."""
    shaper = Shaper(DT, Reference((0.0, 0.0, 0.0), velocity, acceleration))
    shaper.velocity((0.0, 0.0, 0.0), STOPPING)
    for _ in range(5000):
        state = shaper.step()
        assert STOPPING.contains(state.qdot, 1e-9), state.qdot
        if shaper.finished:
            break
    assert shaper.finished and state.qdot == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_the_end_of_a_trajectory_stops_to_rest_without_a_jump():
    daisy = Daisy(1.0, 0.7, 0.2, 5, 2 * math.pi / 25.0, (0.5, 0.5))
    m = motion()
    m.follow(daisy, 3.0, approach=False)
    samples = run(m, 0.0, 5.0)
    assert m.trajectory_done and m.source == "hold"
    # the daisy starts with a jump from rest (no approach); after that, no jump at its end or anywhere
    check_continuous_and_inside(samples[5:])
    stop = [r for t, r in samples if t > 3.0]
    assert max(abs(r.qddot[0]) for r in stop) <= 0.5 + 1e-9  # within the stop's deceleration


def test_a_stop_decelerates_at_the_stopping_limits_not_the_commands():
    """The stop's own limits (here half the commands'): a stop shaped with the commands' limits fails."""
    gentle = ShapingLimits(LOWER, UPPER, (0.25, 0.25, 0.5), (2.5, 2.5, 5.0))
    m = Motion(DT, COMMANDS, gentle)
    m.velocity((0.2, 0.0, 0.0), 10.0)
    run(m, 0.0, 2.0)
    m.stop()
    stop = run(m, 2.0, 2.0)
    check_continuous_and_inside(stop, limits=gentle)
    deceleration = max(abs(r.qddot[0]) for _, r in stop)
    assert 0.9 * 0.25 < deceleration <= 0.25 + 1e-9 and stop[-1][1].qdot == pytest.approx((0.0, 0.0, 0.0))


def test_reframe_carries_the_held_reference_s_offset_from_the_pose_round_with_the_frame():
    """Held 0.1 m ahead of the robot in x; the frame turned a quarter round: still 0.1 m ahead, now in y."""
    m = motion()
    m.goal((1.0, 0.0, 0.0))
    run(m, 0.0, 10.0)
    m.reframe((0.9, 0.0, 0.0), (0.0, 2.0, math.pi / 2))
    assert m.state.q == pytest.approx((0.0, 2.1, math.pi / 2))
