"""The control step: the torque limit per wheel, and no NaN or infinity ever reaching the wheels."""

import math

import pytest
from hypothesis import given, strategies as st

from omr_rt.config import ControllerConfig, RobotConfig
from omr_rt.control.controllers import make_controller
from omr_rt.control.estimation import WheelOdometry
from omr_rt.control.model import RobotModel
from omr_rt.control.step import ControlStep, clamp
from omr_rt.control.trajectories import Reference
from omr_rt.errors import ControlFault

MODEL = RobotModel.from_config(RobotConfig())
AT_REST = Reference((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
FAR = Reference((4.0, -3.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # 5 m and 2 rad away: large torques


def step(limit_nm=10.0, kind="bv"):
    return ControlStep(WheelOdometry(MODEL), make_controller(kind, MODEL, ControllerConfig()), limit_nm)


@pytest.mark.parametrize("wheel", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_clamp_saturates_each_wheel_with_its_own_sign(wheel, sign):
    asked = [0.25, -0.5, 0.75]
    asked[wheel] = sign * 3.0
    limited = clamp(tuple(asked), 1.0)
    expected = [0.25, -0.5, 0.75]
    expected[wheel] = sign * 1.0
    assert limited == tuple(expected)


def test_clamp_keeps_torques_inside_the_limit_and_at_it_exactly():
    assert clamp((0.999, -0.999, 0.0), 1.0) == (0.999, -0.999, 0.0)
    assert clamp((1.0, -1.0, 1.0), 1.0) == (1.0, -1.0, 1.0)
    assert clamp((1.001, -1.001, -7e9), 1.0) == (1.0, -1.0, -1.0)


def test_step_limits_what_the_controller_asks_per_wheel_and_sign():
    """A reference 5 m away asks for several N m; a 0.05 N m limit saturates every wheel with
    the controller's sign, and the unlimited terms are kept in ``output``."""
    result = step(limit_nm=0.05)(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), FAR)
    asked = result.output.tau
    assert min(abs(t) for t in asked) > 0.05  # every wheel is asked for more than the limit
    assert {math.copysign(1.0, t) for t in asked} == {1.0, -1.0}  # both signs among the wheels
    assert result.tau == tuple(math.copysign(0.05, t) for t in asked)
    unlimited = step(limit_nm=1e6)(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), FAR)
    assert unlimited.tau == asked  # below the limit the command is the controller's own


def test_step_result_carries_time_state_and_reference():
    s = step()
    result = s(1.5, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), AT_REST)
    assert result.t == 1.5 and result.reference is AT_REST
    assert result.q == (0.0, 0.0, 0.0)
    assert result.qdot == pytest.approx(MODEL.body_velocity(0.0, (1.0, 1.0, 1.0)), abs=1e-15)


NON_FINITE = [math.nan, math.inf, -math.inf]


def bad_state(where, wheel, bad):
    values = [0.01, 0.02, 0.03]
    values[wheel] = bad
    return (tuple(values), (0.0, 0.0, 0.0)) if where == "angle" else ((0.0, 0.0, 0.0), tuple(values))


@pytest.mark.parametrize("where, bad", [("angle", math.nan), ("speed", math.nan), ("speed", math.inf),
                                        ("speed", -math.inf)], ids=["angle-nan", "speed-nan", "speed-inf",
                                                                     "speed--inf"])
@pytest.mark.parametrize("wheel", [0, 1, 2])
def test_non_finite_state_is_a_fault(where, bad, wheel):
    s = step()
    s(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), AT_REST)  # the first call sets the odometry's origin
    angles, speeds = bad_state(where, wheel, bad)
    with pytest.raises(ControlFault, match=r"^NaN or infinity in state or command at t = 0\.250 s$"):
        s(0.25, angles, speeds, AT_REST)


@pytest.mark.parametrize("bad", [math.inf, -math.inf], ids=["inf", "-inf"])
def test_infinite_wheel_angle_is_a_fault(bad):
    s = step()
    s(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), AT_REST)
    angles, speeds = bad_state("angle", 0, bad)
    with pytest.raises(ControlFault, match=r"^NaN or infinity in state or command at t = 0\.250 s$"):
        s(0.25, angles, speeds, AT_REST)


@pytest.mark.parametrize("bad", NON_FINITE, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field", ["q", "qdot", "qddot"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_non_finite_command_is_a_fault(bad, field, axis):
    """A bad reference makes the command non-finite while the state is fine: the clamp alone
    would pass a NaN through (every comparison with NaN is false)."""
    values = [0.0, 0.0, 0.0]
    values[axis] = bad
    parts = {"q": (0.0, 0.0, 0.0), "qdot": (0.0, 0.0, 0.0), "qddot": (0.0, 0.0, 0.0), field: tuple(values)}
    with pytest.raises(ControlFault, match=r"^NaN or infinity in state or command at t = 3\.000 s$"):
        step()(3.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), Reference(parts["q"], parts["qdot"], parts["qddot"]))


def test_clamp_alone_passes_nan_through():
    """Why the step checks the command before the clamp: the clamp cannot see a NaN."""
    assert math.isnan(clamp((math.nan, 0.0, 0.0), 1.0)[0])


anything = st.floats(allow_nan=True, allow_infinity=True, width=64)
vec3 = st.tuples(anything, anything, anything)
angle = st.one_of(st.floats(-1e300, 1e300), st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@given(st.tuples(angle, angle, angle), vec3, vec3, vec3)
def test_never_a_non_finite_torque(angles, speeds, q_d, qdot_d):
    s = step(limit_nm=2.0)
    s(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), AT_REST)
    try:
        result = s(0.001, angles, speeds, Reference(q_d, qdot_d, (0.0, 0.0, 0.0)))
    except ControlFault:
        return
    assert all(math.isfinite(t) and abs(t) <= 2.0 for t in result.tau)
    assert all(math.isfinite(v) for v in result.q + result.qdot)
