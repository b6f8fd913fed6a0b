"""The identification's pure parts: the regressor against the plant's step, the torque timeline,
the filter, the least squares with its intervals and refusals, the boards' sample clock."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from omr_rt.config import RobotConfig
from omr_rt.control.integration import euler_step
from omr_rt.control.model import RobotModel
from omr_rt.errors import IdentificationError
from omr_rt.identification.filtering import filter_decimate, hann, overlap_factor
from omr_rt.identification.leastsquares import robust_solve, solve, student_t_975
from omr_rt.identification.logdata import TICK_WINDOW, sample_clock, tick_stamps
from omr_rt.identification.regressor import (PARAMETERS, Geometry, held_torque, interval_rows, parameter_label,
                                             torque_impulse)

finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(mass=st.floats(5, 30), body=st.floats(0.005, 0.05), wheel=st.floats(1e-4, 2e-3),
       viscous=st.lists(st.floats(0, 0.02), min_size=3, max_size=3),
       coulomb=st.lists(st.floats(0, 0.01), min_size=3, max_size=3),
       q=st.lists(st.floats(-3, 3, **finite), min_size=3, max_size=3),
       qdot=st.lists(st.floats(-0.5, 0.5, **finite), min_size=3, max_size=3),
       tau=st.lists(st.floats(-2, 2, **finite), min_size=3, max_size=3))
def test_the_regressor_times_the_parameters_is_the_plants_torque_impulse(mass, body, wheel, viscous, coulomb, q,
                                                                         qdot, tau):
    # one explicit Euler step of eq. (1) with friction, as firmware-sim and the simulator take it
    robot = RobotConfig(mass_kg=mass, body_inertia_kg_m2=body, wheel_inertia_kg_m2=wheel,
                        viscous_friction_nm_s_per_rad=tuple(viscous), coulomb_friction_nm=tuple(coulomb))
    model, dt = RobotModel.from_config(robot), 1e-3
    _, qdot_next = euler_step(model, tuple(q), tuple(qdot), tuple(tau), dt)
    rows = interval_rows(Geometry.from_model(model), np.array([q[2]]), np.array([qdot]), np.array([qdot_next]),
                         np.array([model.wheel_speeds(q[2], tuple(qdot))]), np.array([dt]), np.zeros((1, 3)))
    theta = np.array([mass, body, wheel, *viscous, *coulomb, 0.0])
    assert rows[0] @ theta == pytest.approx(dt * np.array(tau), rel=1e-7, abs=1e-12)


def test_parameters_are_the_config_keys():
    assert [parameter_label(j) for j in (0, 1, 2, 3, 8, 9)] == [
        "mass_kg", "body_inertia_kg_m2", "wheel_inertia_kg_m2", "viscous_friction_nm_s_per_rad of wheel 1",
        "coulomb_friction_nm of wheel 3", "torque_delay_s"]
    for name, _, _ in PARAMETERS[:-1]:
        assert hasattr(RobotConfig(), name)


def test_torque_impulse_and_held_torque_of_a_timeline():
    times, torques = np.array([0.0, 1.0, 3.0]), np.array([2.0, -1.0, 5.0])  # zero before t = 0
    impulse = torque_impulse(times, torques, np.array([0.5, -1.0, 2.5]), np.array([2.0, 0.5, 4.0]))
    assert impulse == pytest.approx([2 * 0.5 - 1 * 1.0, 2 * 0.5, -1 * 0.5 + 5 * 1.0])
    assert held_torque(times, torques, np.array([-1.0, 0.0, 2.9, 3.0, 10.0])).tolist() == [0, 2, -1, 5, 5]


def test_hann_windows_a_hop_apart_weigh_every_sample_once():
    hop = 7
    total = np.zeros(10 * hop)
    for n in range(9):
        total[n * hop:n * hop + 2 * hop] += hann(hop)
    assert total[hop:-hop] == pytest.approx(np.ones(8 * hop))
    rows = filter_decimate(np.ones((10 * hop, 2)), hop)
    assert rows.shape == (9, 2) and rows == pytest.approx(np.full((9, 2), hop))
    assert overlap_factor(hop) == pytest.approx(4 / 3)  # sin^2 windows overlapping by half: rho = 1/6


def test_student_t_quantiles():
    for dof, t in ((10, 2.2281), (30, 2.0423), (100, 1.9840), (10000, 1.9602)):
        assert student_t_975(dof) == pytest.approx(t, abs=1e-3)


def _regression(rng, n=400, noise=0.1):
    A = rng.normal(size=(n, 4)) * [1.0, 10.0, 0.1, 3.0]
    theta = np.array([2.0, -0.5, 7.0, 0.0])
    return A, theta, A @ theta + rng.normal(scale=noise, size=n)


def test_the_95_percent_intervals_cover_the_truth_95_percent_of_the_time():
    rng = np.random.default_rng(5)
    trials, covered = 400, np.zeros(4)
    for _ in range(trials):
        A, theta, u = _regression(rng, n=60)
        fit = solve(A, u)
        covered += (fit.low <= theta) & (theta <= fit.high)
    share = covered / trials  # binomial: 0.95 +- 0.011 (one sigma)
    assert np.all((0.915 < share) & (share < 0.985)), share


def test_a_zero_or_dependent_column_is_refused_naming_its_parameter():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(200, 10))
    A[:, 2] = 0.0
    with pytest.raises(IdentificationError, match="^wheel_inertia_kg_m2 is not excited: its regressor is zero"):
        solve(A, rng.normal(size=200))
    A = rng.normal(size=(200, 10))
    A[:, 1] = 0.5 * A[:, 0] + 1e-9 * rng.normal(size=200)  # body inertia and mass cannot be told apart
    with pytest.raises(IdentificationError, match="(mass_kg|body_inertia_kg_m2) is not excited: its regressor is "
                                                  "nearly a combination"):
        solve(A, rng.normal(size=200))
    with pytest.raises(IdentificationError, match="too little data"):
        solve(A[:15], rng.normal(size=15))


def test_robust_solve_leaves_out_the_windows_an_event_hit():
    rng = np.random.default_rng(2)
    A, theta, u = _regression(rng, n=600, noise=0.01)
    hit = [30, 31, 32, 300, 301, 302, 450]  # the rows of three windows of three
    u[hit] += 5.0
    plain, robust = solve(A, u), robust_solve(A, u, group=3)
    assert np.abs(plain.values - theta).max() > 0.02  # far beyond the noise's 5e-4
    assert robust.values == pytest.approx(theta, abs=5e-3)
    assert not robust.used[hit].any() and robust.used.sum() == 600 - 9
    assert robust.rows == 591


def test_tick_stamps_find_the_boards_ticks_under_late_stamps_drift_and_a_miscount():
    """Stamps are the ticks (a clock 100 ppm fast against the host's) plus a delay that is never
    negative: 5-60 us mostly, milliseconds for 2 % of the samples (a stalled sender). Over the last
    2 % the boards' times were miscounted by three periods (a stall at a standstill). The ticks are
    found within the delay's floor, however late the stamps that stood in for them came, except
    within half a window of the miscount."""
    rng = np.random.default_rng(4)
    period = 1e-3
    times = np.arange(20_000) * period
    ticks = 1000.0 + times * (1 + 100e-6)
    delay = rng.uniform(5e-6, 6e-5, size=len(times))
    stalled = rng.choice(len(times), size=400, replace=False)
    delay[stalled] += rng.uniform(5e-4, 3e-3, size=400)
    counted = times.copy()
    counted[19_600:] += 3 * period
    found = tick_stamps(ticks + delay, counted)
    # within 20 us: the delay's floor (5 us), the 5th percentile's share of its spread (3 us), the
    # drift over half a window (5 us), more at the ends, where the window is one-sided; the stamps
    # themselves are 32 us late on average and 0.5-3 ms at the stalls, and one line through all of
    # them, shifted by the miscount, is 2 ms off
    error = np.abs(found - ticks)
    near = np.abs(np.arange(len(times)) - 19_600) <= TICK_WINDOW // 2
    assert error[~near].max() < 2e-5 and near.sum() == TICK_WINDOW


def test_sample_clock_counts_whole_periods_through_late_stamps_and_stalls():
    rng = np.random.default_rng(3)
    period = 1e-3
    ticks = np.concatenate([np.arange(0, 500), np.arange(503, 900), [912], np.arange(913, 1500)])  # skipped ticks
    lateness = rng.uniform(0, 6e-4, size=len(ticks))  # more than half a period, often
    lateness[[100, 101, 600]] = [4e-3, 3.2e-3, 9e-3]  # stalled machines: stamps many periods late
    stamps = 1000.0 + ticks * period + lateness
    speeds = np.tile([2.0, -1.0, 0.5], (len(ticks), 1))  # rad/s: the wheels turn steadily
    angles = ticks[:, None] * period * speeds
    assert sample_clock(stamps, angles, speeds, period) == pytest.approx((ticks - ticks[0]) * period, abs=1e-12)
    # standing still: the stamps' differences, rounded
    still = sample_clock(stamps[:50], np.zeros((50, 3)), np.zeros((50, 3)), period)
    assert np.all(np.diff(still) > 0.999 * period) and math.isclose(still[-1], 49 * period, rel_tol=0.05)
