"""The controlled stop's reference and the trajectory placement: pure math, checked by sampling."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from omr_rt.control.stopping import Deceleration, StopLimits, safe_start_acceleration
from omr_rt.control.trajectories import Circle, Placed, Reference

LOWER, UPPER = (-0.1875, -0.1875, -0.3375), (0.2375, 0.2375, 0.2875)  # the paper's bounds, shrunk by Delta
DECELERATION, JERK = (0.5, 0.5, 1.0), (5.0, 5.0, 10.0)


def samples(reference, t0, t1, dt=1e-3):
    n = int(round((t1 - t0) / dt))
    return [(t0 + k * dt, reference.sample(t0 + k * dt)) for k in range(n + 1)]


def test_an_acceleration_that_would_carry_the_velocity_out_is_dropped():
    # 0.23 m/s rising at 0.3 m/s^2 with 5 m/s^3: it would reach 0.23 + 0.009 > 0.2375
    assert safe_start_acceleration(0.23, 0.3, 5.0, -0.1875, 0.2375) == 0.0
    assert safe_start_acceleration(0.10, 0.3, 5.0, -0.1875, 0.2375) == 0.3  # room to turn round
    assert safe_start_acceleration(0.23, -0.3, 5.0, -0.1875, 0.2375) == -0.3  # already braking
    assert safe_start_acceleration(-0.18, -0.3, 5.0, -0.1875, 0.2375) == 0.0


def test_deceleration_is_continuous_then_rests_within_its_limits():
    start = Reference((1.0, 2.0, 0.5), (0.2, -0.15, 0.25), (0.05, 0.0, -0.2))
    stop = Deceleration(start, 7.0, DECELERATION, JERK, LOWER, UPPER)
    assert stop.sample(7.0) == start  # no jump in q_d, qdot_d, qddot_d
    assert stop.sample(6.0) == start  # before it began: where it begins
    path = samples(stop, 7.0, 7.0 + stop.duration_s + 0.5)
    for (_, a), (_, b) in zip(path, path[1:]):
        for i in range(3):
            assert abs(b.qddot[i]) <= DECELERATION[i] + 1e-9
            assert abs(b.qddot[i] - a.qddot[i]) <= JERK[i] * 1e-3 + 1e-9
            assert abs(b.q[i] - a.q[i] - 1e-3 * (a.qdot[i] + b.qdot[i]) / 2) < 1e-6  # q_d integrates qdot_d
    rest = stop.sample(7.0 + stop.duration_s + 1.0)
    assert rest.qdot == pytest.approx((0.0, 0.0, 0.0), abs=1e-12) and rest.qddot == pytest.approx((0, 0, 0), abs=1e-12)
    # the slowest axis sets it (the axes stop together): x from 0.2 m/s at 0.5 m/s^2, 0.4 s, plus the
    # 0.1 s the jerk limit takes to reach that deceleration
    assert 0.4 <= stop.duration_s <= 0.4 + 0.1 + 0.05


inside = st.tuples(*(st.floats(lo, hi) for lo, hi in zip(LOWER, UPPER)))
accelerations = st.tuples(*(st.floats(-2.0, 2.0) for _ in range(3)))


@settings(max_examples=150, deadline=None)
@given(inside, accelerations)
def test_the_stop_keeps_condition_14_from_any_state_that_kept_it(velocity, acceleration):
    stop = Deceleration(Reference((0.0, 0.0, 0.0), velocity, acceleration), 0.0, DECELERATION, JERK, LOWER, UPPER)
    for _, r in samples(stop, 0.0, stop.duration_s + 0.01):
        for v, lo, hi in zip(r.qdot, LOWER, UPPER):
            assert lo - 1e-9 <= v <= hi + 1e-9


def test_stop_limits_say_when_it_is_at_rest():
    limits = StopLimits(DECELERATION, JERK, LOWER, UPPER, (0.01, 0.01, 0.02), 3.0)
    assert limits.at_rest((0.005, -0.009, 0.019)) and not limits.at_rest((0.005, -0.011, 0.0))
    assert not limits.at_rest((0.0, 0.0, -0.02))


@given(st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 30.0))
def test_a_placed_trajectory_is_the_same_motion_moved_and_turned(heading, ox, oy, t):
    inner = Circle(0.3, 2 * math.pi / 25.0, (0.5, 0.5), 0.5)
    placed = Placed(inner, (ox, oy, heading))
    r, p = inner.sample(t), placed.sample(t)
    c, s = math.cos(heading), math.sin(heading)
    assert p.q[0] == pytest.approx(ox + c * r.q[0] - s * r.q[1]) and p.q[2] == pytest.approx(heading + r.q[2])
    # speeds are kept; the derivative of the placed position is the placed velocity
    assert math.hypot(*p.qdot[:2]) == pytest.approx(math.hypot(*r.qdot[:2]))
    h = 1e-6
    ahead = placed.sample(t + h)
    for i in range(3):
        assert (ahead.q[i] - p.q[i]) / h == pytest.approx(p.qdot[i], abs=1e-4)
        assert (ahead.qdot[i] - p.qdot[i]) / h == pytest.approx(p.qddot[i], abs=1e-4)
    identity = Placed(inner, (0.0, 0.0, 0.0)).sample(t)
    assert all(a == pytest.approx(b, abs=1e-12) for a, b in zip(identity, r))
