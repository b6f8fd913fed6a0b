import json
import math

import pytest
from hypothesis import given, settings, strategies as st

from omr_rt.cli.main import main
from omr_rt.config import ControllerConfig, TrajectoryConfig
from omr_rt.config.schema import ExcitationConfig
from omr_rt.control.excitation import Multisine, speed_room
from omr_rt.errors import TrajectoryError
from omr_rt.control.trajectories import NAMES, Hold, check_condition_14, make_trajectory


@pytest.mark.parametrize("name", NAMES)
def test_analytic_derivatives_match_finite_differences(name):
    traj = make_trajectory(TrajectoryConfig(), name, ControllerConfig())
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


def test_excitation_starts_and_ends_at_rest_at_its_start_pose():
    cfg = ExcitationConfig(period_s=30.0, start_pose=(0.1, -0.2, 0.3))
    traj = make_trajectory(TrajectoryConfig(excitation=cfg), "excitation", ControllerConfig())
    for t in (0.0, 30.0):
        ref = traj.sample(t)
        assert ref.q == pytest.approx((0.1, -0.2, 0.3), abs=1e-12)
        assert ref.qdot == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert max(abs(traj.sample(t).q[0] - 0.1) for t in range(30)) > 0.05  # and moves in between


def test_excitation_needs_the_bounds_it_is_sized_from():
    with pytest.raises(TypeError):
        make_trajectory(TrajectoryConfig(), "excitation")


@settings(max_examples=40, deadline=None)
@given(lower=st.lists(st.floats(-2.0, -0.05), min_size=3, max_size=3),
       upper=st.lists(st.floats(0.05, 2.0), min_size=3, max_size=3),
       delta_share=st.floats(0.01, 0.9), fraction=st.floats(0.05, 1.0), period=st.floats(5.0, 60.0))
def test_excitation_satisfies_condition_14_by_construction(lower, upper, delta_share, fraction, period):
    # any bounds and delta with zero inside the dead zone (what the config allows)
    delta = tuple(delta_share * min(-lo, hi) for lo, hi in zip(lower, upper))
    controller = ControllerConfig(lower_bounds=tuple(lower), upper_bounds=tuple(upper), delta=delta)
    traj = Multisine.from_config(ExcitationConfig(period_s=period, velocity_fraction=fraction), controller)
    room = speed_room(controller)
    for axis in range(3):
        assert traj.peak_speed()[axis] == pytest.approx(fraction * room[axis], rel=1e-12)
    check_condition_14(traj, controller, period, step_s=period / 3000)


def test_excitation_uses_most_of_the_room():
    controller = ControllerConfig()
    traj = make_trajectory(TrajectoryConfig(), "excitation", controller)
    peaks = [max(abs(traj.sample(k * 0.01).qdot[i]) for k in range(3001)) for i in range(3)]
    for peak, room in zip(peaks, speed_room(controller)):
        assert 0.5 * 0.9 * room < peak <= 0.9 * room  # the bound is a worst case the phases rarely reach


def test_simulate_and_check_config_take_the_excitation(capsys, tmp_path):
    assert main(["simulate", "--trajectory", "excitation", "--duration", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["trajectory"] == "excitation" and summary["max_bound_violation"] == [0.0, 0.0, 0.0]
    assert max(summary["final_position_error"]) < 0.01  # it starts on the reference, at rest
    cfg = tmp_path / "exc.toml"
    cfg.write_text('[trajectory]\nname = "excitation"\nduration_s = 30.0\n')
    assert main(["check-config", str(cfg)]) == 0
    assert "condition (14) holds for excitation over 30 s" in capsys.readouterr().out
