import math

import numpy as np
from hypothesis import given, strategies as st

from omr_rt.control import numpy_oracle as reference
from omr_rt.config import RobotConfig
from omr_rt.control.model import RobotModel

ROBOT = RobotConfig()
MODEL = RobotModel.from_config(ROBOT)
angles = st.floats(-20.0, 20.0, allow_nan=False)
speeds = st.floats(-5.0, 5.0, allow_nan=False)
vec3 = st.tuples(speeds, speeds, speeds)


def test_inertia_matches_eq2_and_is_spd():
    M = np.array(MODEL.inertia_matrix())
    r, L, J = 0.0625, 0.287, 5.82e-4
    assert M[0, 0] == M[1, 1] == 11.83 + 3 * J / (2 * r * r)
    assert math.isclose(M[2, 2], 0.0127 + 3 * J * L * L / (r * r))
    assert np.allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@given(angles)
def test_input_matrix_matches_printed_eq2(phi):
    assert np.allclose(np.array(MODEL.input_matrix(phi)), reference.input_matrix(ROBOT, phi), atol=1e-12)


@given(angles)
def test_input_matrix_invertible_and_closed_form_inverse(phi):
    B = np.array(MODEL.input_matrix(phi))
    B_inv = np.array(MODEL.input_matrix_inverse(phi))
    assert abs(np.linalg.det(B)) > 1.0  # |det| is constant: 3 sqrt(3) L / (2 r^3) ~ 2.7e3
    assert np.allclose(B_inv @ B, np.eye(3), atol=1e-12)
    assert np.allclose(B_inv, np.linalg.inv(B), atol=1e-12)


@given(angles, vec3)
def test_generalized_force_and_wheel_torques_are_inverse(phi, tau):
    force = MODEL.generalized_force(phi, tau)
    assert np.allclose(force, np.array(MODEL.input_matrix(phi)) @ tau, atol=1e-9)
    assert np.allclose(MODEL.wheel_torques(phi, force), tau, atol=1e-9)


@given(angles, vec3)
def test_wheel_kinematics_round_trip(phi, qdot):
    wheels = MODEL.wheel_speeds(phi, qdot)
    assert np.allclose(wheels, np.array(MODEL.input_matrix(phi)).T @ qdot, atol=1e-9)
    assert np.allclose(MODEL.body_velocity(phi, wheels), qdot, atol=1e-9)


def test_pure_rotation_turns_all_wheels_equally():
    # phidot = 1 rad/s: each wheel rolls L/r rad/s
    assert np.allclose(MODEL.wheel_speeds(0.3, (0.0, 0.0, 1.0)), [0.287 / 0.0625] * 3)


@given(angles, vec3, vec3)
def test_forward_dynamics_matches_eq1(phi, qdot, tau):
    q = (0.1, -0.2, phi)
    M = reference.inertia_matrix(ROBOT)
    C = reference.coriolis_matrix(ROBOT, np.array(qdot))
    expected = np.linalg.solve(M, reference.input_matrix(ROBOT, phi) @ tau - C @ qdot)
    assert np.allclose(MODEL.forward_dynamics(q, qdot, tau), expected, atol=1e-9)


def test_coriolis_does_no_work():
    qdot = (0.3, -0.7, 1.1)
    assert abs(float(np.dot(qdot, MODEL.coriolis_force(qdot)))) < 1e-15
