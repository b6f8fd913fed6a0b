"""Wheel odometry against exact motion: a constant body twist drives the robot along a circular arc."""

import math

import pytest

from omr_rt.config import RobotConfig
from omr_rt.control.estimation import WheelOdometry
from omr_rt.control.model import RobotModel, rotate

MODEL = RobotModel.from_config(RobotConfig())
START = (0.4, -0.3, 0.7)  # m, m, rad: off the origin, so that offsets and heading signs show
TWIST = (0.3, 0.1, 0.8)  # robot-frame velocity [m/s, m/s, rad/s], constant
DT, STEPS = 0.01, 500  # 5 s in 10 ms steps: 4 rad of heading, most of a circle


def exact_pose(t):
    """The pose after t seconds of TWIST from START: qdot = Rot(phi) v with phi = phi0 + w t, integrated."""
    x0, y0, p0 = START
    vx, vy, w = TWIST
    p = p0 + w * t
    # integral of Rot(p0 + w s) (vx, vy) ds over [0, t]
    sx, cx = math.sin(p) - math.sin(p0), math.cos(p) - math.cos(p0)
    return (x0 + (vx * sx + vy * cx) / w, y0 + (-vx * cx + vy * sx) / w, p)


def wheel_motion(k):
    """Wheel angles [rad] and speeds [rad/s] at step k. The rolling constraint thetadot = B(phi)^T qdot
    with qdot = Rot(phi) v is B(0)^T v, the same at every heading: angles grow linearly."""
    speeds = MODEL.wheel_speeds(0.0, TWIST)
    return tuple(s * k * DT for s in speeds), speeds


def position_error(pose, t):
    x, y, _ = exact_pose(t)
    return math.hypot(pose[0] - x, pose[1] - y)


def start_of_step_odometry():
    """What the odometry would give with the heading at the start of each increment (the rule it
    does not use), for the margin."""
    pose = START
    last = wheel_motion(0)[0]
    for k in range(1, STEPS + 1):
        angles = wheel_motion(k)[0]
        body = MODEL.body_frame_velocity(tuple(a - b for a, b in zip(angles, last)))
        dx, dy, dp = rotate(pose[2], body)
        pose, last = (pose[0] + dx, pose[1] + dy, pose[2] + dp), angles
    return pose


def test_the_arc_by_mid_heading_odometry_within_tolerance_a_start_heading_would_miss():
    """Mid heading: each step's chord is the exact one shortened by sinc(w dt / 2), about
    (w dt)^2 / 24 = 2.7e-6 of the path (1.6 m): under 5 um. The start-of-step heading turns each chord
    by w dt / 2 = 4 mrad: millimetres. The tolerance, 20 um, sits between them."""
    odometry = WheelOdometry(MODEL, START)
    for k in range(STEPS + 1):
        angles, speeds = wheel_motion(k)
        pose, velocity = odometry.update(angles, speeds)
    t = STEPS * DT
    mid_error = position_error(pose, t)
    start_error = position_error(start_of_step_odometry(), t)
    tolerance = 20e-6
    assert mid_error < tolerance < start_error
    assert start_error > 100 * mid_error  # the margin: mid 1.9e-6 m, start 2.9e-3 m (1500 times)
    assert pose[2] == pytest.approx(exact_pose(t)[2], abs=1e-12)
    assert odometry.pose == pose
    # the velocity is the twist rotated to the world frame at the estimated heading
    assert velocity == pytest.approx(rotate(pose[2], TWIST), abs=1e-12)
    assert odometry.velocity == velocity


def test_error_stays_within_tolerance_at_every_step():
    odometry = WheelOdometry(MODEL, START)
    worst = 0.0
    for k in range(STEPS + 1):
        pose, _ = odometry.update(*wheel_motion(k))
        worst = max(worst, position_error(pose, k * DT), abs(pose[2] - exact_pose(k * DT)[2]))
    assert worst < 20e-6


def test_first_update_sets_the_origin_of_the_angles_and_keeps_the_initial_pose():
    odometry = WheelOdometry(MODEL, START)
    assert odometry.pose == START and odometry.velocity == (0.0, 0.0, 0.0)  # at rest until told otherwise
    pose, velocity = odometry.update((5.0, -2.0, 11.0), (0.0, 0.0, 0.0))  # encoder angles need not start at 0
    assert pose == START and velocity == (0.0, 0.0, 0.0)
    pose, _ = odometry.update((5.0, -2.0, 11.0), (0.0, 0.0, 0.0))
    assert pose == START  # no increment: no motion
    default = WheelOdometry(MODEL)
    assert default.update((1.0, 2.0, 3.0), (0.0, 0.0, 0.0))[0] == (0.0, 0.0, 0.0)


def test_pure_rotation_turns_in_place():
    """All wheels 1 rad: the heading turns r / L rad and the position stays."""
    odometry = WheelOdometry(MODEL, START)
    odometry.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pose, _ = odometry.update((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    r, L = MODEL.wheel_radius_m, MODEL.wheel_distance_m
    assert pose == pytest.approx((START[0], START[1], START[2] + r / L), abs=1e-12)
