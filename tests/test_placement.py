"""The start of a shaped reference and the trajectory placement: pure math, checked by sampling."""

import math

import pytest
from hypothesis import given, strategies as st

from omr_rt.control.shaper import safe_start_acceleration
from omr_rt.control.trajectories import Circle, Placed

def test_an_acceleration_that_would_carry_the_velocity_out_is_dropped():
    # 0.23 m/s rising at 0.3 m/s^2 with 5 m/s^3: it would reach 0.23 + 0.009 > 0.2375
    assert safe_start_acceleration(0.23, 0.3, 5.0, -0.1875, 0.2375) == 0.0
    assert safe_start_acceleration(0.10, 0.3, 5.0, -0.1875, 0.2375) == 0.3  # room to turn round
    assert safe_start_acceleration(0.23, -0.3, 5.0, -0.1875, 0.2375) == -0.3  # already braking
    assert safe_start_acceleration(-0.18, -0.3, 5.0, -0.1875, 0.2375) == 0.0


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
