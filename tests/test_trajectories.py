import math

import pytest

from omr_rt.config import ControllerConfig, TrajectoryConfig
from omr_rt.errors import TrajectoryError
from omr_rt.control.trajectories import NAMES, Hold, check_condition_14, make_trajectory


@pytest.mark.parametrize("name", NAMES)
def test_analytic_derivatives_match_finite_differences(name):
    traj = make_trajectory(TrajectoryConfig(), name)
    h = 1e-5
    for t in (0.0, 1.3, 7.7, 19.1):
        ref = traj.sample(t)
        plus, minus = traj.sample(t + h), traj.sample(t - h)
        for i in range(3):
            assert math.isclose(ref.qdot[i], (plus.q[i] - minus.q[i]) / (2 * h), abs_tol=1e-6)
            assert math.isclose(ref.qddot[i], (plus.qdot[i] - minus.qdot[i]) / (2 * h), abs_tol=1e-6)


def test_daisy_is_eq41():
    traj = make_trajectory(TrajectoryConfig(), "daisy")
    ref = traj.sample(0.0)
    # external radius b (a + r) = 0.34 around (0.5, 0.5); phi_d = cos(0) = 1
    assert ref.q == pytest.approx((0.84, 0.5, 1.0))
    quarter = traj.sample(25.0 / 4)
    assert quarter.q[2] == pytest.approx(0.0, abs=1e-12)


def test_paper_daisy_satisfies_condition_14():
    check_condition_14(make_trajectory(TrajectoryConfig()), ControllerConfig(), 25.0)


def test_violation_names_axis_time_and_values():
    tight = ControllerConfig(lower_bounds=(-0.15, -0.2, -0.35))
    with pytest.raises(TrajectoryError) as err:
        check_condition_14(make_trajectory(TrajectoryConfig()), tight, 25.0)
    text = str(err.value)
    assert "on x at t = " in text and "[-0.1375, 0.2375]" in text


def test_hold_keeps_the_end_pose():
    traj = Hold(make_trajectory(TrajectoryConfig()), 10.0)
    end = traj.sample(10.0)
    later = traj.sample(12.5)
    assert later.q == end.q and later.qdot == (0.0, 0.0, 0.0)
