"""From runs to identified parameters: regression per log, filtered, stacked, solved, judged.

:func:`identify` takes :class:`~omr_rt.identification.logdata.RunData` (read by
``logdata``) and is pure from there: the wheel samples give the pose's heading
and the body velocity as the daemon's estimator does (eq. (2)), each interval
between samples gives one equation per wheel (:mod:`.regressor`), the
equations are low-pass filtered and decimated (:mod:`.filtering`) and solved
(:mod:`.leastsquares`). What the fit cannot use is refused with one line:
no motion; velocities outside the run's bounds (a CT run leaves them: see
:func:`check_inside_bounds`); a parameter that is not excited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.model import AXES, RobotModel
from ..errors import IdentificationError
from .filtering import filter_decimate, overlap_factor
from .leastsquares import Fit, check_excitation, robust_solve
from .logdata import MOTION_FLOOR_RAD_S, RunData
from .regressor import Geometry, body_velocity, heading_change, held_torque, interval_rows, torque_impulse

# the filter window [s]: longer smooths noisy speed estimates better, shorter loses less data around
# an event the model has no term for (the window is left out, see leastsquares.robust_solve)
WINDOW_S = 0.2
# a torque sent this close before a sample may have taken effect at it or a step later (on firmware-sim:
# after the boards read their frames, before they sent the sample); the two intervals are left out
AMBIGUOUS_S = 2e-4
# a run counts as outside its bounds when a velocity exceeds a bound by more than this share of it
# for longer than BOUNDS_TIME_S in all (BV overshoots by about 3 % for a few ms, more under VM stalls)
BOUNDS_MARGIN = 0.2
BOUNDS_TIME_S = 0.05


@dataclass(frozen=True)
class Regression:
    """Filtered equations of one or more runs: A (rows, parameters), u (rows,) [N m s], the wheel,
    run and time [s] (the window's centre) of each row. A row's impulse over its window, divided
    by ``window_weight_s``, is the window's mean torque [N m]."""

    A: np.ndarray
    u: np.ndarray
    wheel_of_row: np.ndarray
    run_of_row: np.ndarray
    time_of_row: np.ndarray
    window_weight_s: float
    intervals: int  # equations before filtering


@dataclass(frozen=True)
class Identification:
    fit: Fit
    regression: Regression
    geometry: Geometry
    runs: tuple[str, ...]
    robot: object  # the runs' RobotConfig: the nominal values and the geometry the fit took as known

    @property
    def residual_nm(self) -> float:
        """RMS of the fit's residual as a mean wheel torque over a window [N m]."""
        return self.fit.residual_rms / self.regression.window_weight_s


def motion_states(run: RunData, geometry: Geometry):
    """(phi (N,), qdot (N, 3)): the heading from the wheel angles (from the stored start pose), and
    the world velocity B(phi)^-T thetadot, as the daemon estimated them."""
    start = run.config.simulation.initial_pose[2]
    phi = start + heading_change(geometry, run.wheel_angles - run.wheel_angles[0])
    return phi, body_velocity(geometry, phi, run.wheel_speeds)


def check_inside_bounds(run: RunData, qdot: np.ndarray) -> None:
    """Refuse a run whose velocities leave its [controller] bounds.

    The bounds are the speeds the user trusts the robot at (the paper sets them
    from its physical limits; faster, wheels slip and the rolling constraint
    that turns wheel speeds into qdot, eq. (2), fails). A BV run stays inside;
    a CT run does not (the paper's figure 6), so its data comes from where the
    model is not trusted, and the robot was run past its limits.
    """
    lower, upper = np.array(run.config.controller.lower_bounds), np.array(run.config.controller.upper_bounds)
    out = (qdot < lower * (1 + BOUNDS_MARGIN)) | (qdot > upper * (1 + BOUNDS_MARGIN))
    dt = np.diff(run.times, prepend=run.times[0])
    time_out = (out.any(axis=1) * dt).sum()
    if time_out > BOUNDS_TIME_S:
        axis = int(np.argmax(out.sum(axis=0)))
        peak = qdot[:, axis][np.argmax(np.abs(qdot[:, axis]))]
        kind = f"a {run.info.controller.upper()} run: " if run.info.controller in ("bv", "ct") else ""
        raise IdentificationError(
            f"{run.path}: {kind}the velocities leave the run's bounds for {time_out:.2f} s ({AXES[axis]} reaches "
            f"{peak:.3g} against [{lower[axis]:g}, {upper[axis]:g}]); the model is fitted only where the robot "
            "is trusted to roll: record a BV run (omr-rt run --trajectory excitation)")


def regular_intervals(run: RunData) -> np.ndarray:
    """(N - 1,) True for the intervals the regression can take as they are: one sample period
    long (not across a lost frame or a stalled machine, whose state at the start would stand
    for several steps) and clear of an ambiguous torque (:data:`AMBIGUOUS_S`)."""
    regular = np.abs(np.diff(run.times) - run.period_s) < 1e-3 * run.period_s
    if run.lockstep:  # the boards wait for the torques: nothing is ambiguous
        return regular
    last = len(regular) - 1
    for sent in run.torque_stamps:
        after = np.searchsorted(run.stamps, sent, side="right")  # the first sample sent after it
        inside = after < len(run.stamps)
        close = after[inside][run.stamps[after[inside]] - sent[inside] < AMBIGUOUS_S]
        regular[np.clip(close - 1, 0, last)] = False
        regular[np.clip(close, 0, last)] = False
    return regular


def hop_of(run: RunData, window_s: float) -> int:
    """Intervals between filtered rows: half a window."""
    return max(1, int(round(window_s / (2 * run.period_s))))


def regression_of(run: RunData, geometry: Geometry, window_s: float = WINDOW_S):
    """(A (W, 3, p), u (W, 3), times (W,), intervals) of one run: its interval equations, filtered."""
    if not np.abs(run.wheel_speeds).max() > MOTION_FLOOR_RAD_S:
        raise IdentificationError(f"{run.path}: no motion: no wheel turned faster than {MOTION_FLOOR_RAD_S:g} rad/s")
    phi, qdot = motion_states(run, geometry)
    check_inside_bounds(run, qdot)
    t = run.times
    starts, ends = t[:-1], t[1:]
    dt = ends - starts
    impulse = np.stack([torque_impulse(run.torque_times[i], run.torque_values[i], starts, ends)
                        for i in range(3)], axis=1)
    change = np.stack([held_torque(run.torque_times[i], run.torque_values[i], ends)
                       - held_torque(run.torque_times[i], run.torque_values[i], starts) for i in range(3)], axis=1)
    speeds = run.wheel_speeds
    moving = (np.abs(speeds[:-1]).max(axis=1) > MOTION_FLOOR_RAD_S) | (np.abs(speeds[1:]).max(axis=1)
                                                                         > MOTION_FLOOR_RAD_S)
    keep = moving & regular_intervals(run)
    rows = interval_rows(geometry, phi[:-1][keep], qdot[:-1][keep], qdot[1:][keep], speeds[:-1][keep],
                         dt[keep], change[keep])
    hop = hop_of(run, window_s)
    times = filter_decimate(starts[keep] + 0.5 * dt[keep], hop) / hop  # the windows sum to hop
    return filter_decimate(rows, hop), filter_decimate(impulse[keep], hop), times, int(keep.sum())


def identify(runs: list[RunData], window_s: float = WINDOW_S) -> Identification:
    """Fit eq. (1) with wheel friction to the runs together; refuses what cannot be identified."""
    if not runs:
        raise IdentificationError("no logs given")
    robot = runs[0].config.robot
    for run in runs[1:]:
        other = run.config.robot
        if (other.wheel_radius_m, other.wheel_distance_m, other.wheel_angles_deg) != (
                robot.wheel_radius_m, robot.wheel_distance_m, robot.wheel_angles_deg):
            raise IdentificationError(f"{run.path}: another robot's geometry ([robot] wheel_radius_m, "
                                      f"wheel_distance_m, wheel_angles_deg) than {runs[0].path}")
    geometry = Geometry.from_model(RobotModel.from_config(robot))
    hops = {hop_of(run, window_s) * run.period_s for run in runs}
    if len(hops) > 1:
        raise IdentificationError("the logs were sampled at different periods: identify them one by one")
    blocks, intervals = [], 0
    for run in runs:
        A, u, times, n = regression_of(run, geometry, window_s)
        blocks.append((A, u, times))
        intervals += n
    A = np.concatenate([a.reshape(-1, a.shape[-1]) for a, _, _ in blocks])
    u = np.concatenate([b.reshape(-1) for _, b, _ in blocks])
    wheel_of_row = np.concatenate([np.tile(np.arange(3), len(t)) for _, _, t in blocks])
    run_of_row = np.concatenate([np.full(3 * len(t), i) for i, (_, _, t) in enumerate(blocks)])
    time_of_row = np.concatenate([np.repeat(t, 3) for _, _, t in blocks])
    fit = robust_solve(A, u, 3, overlap_factor(hop_of(runs[0], window_s)))
    check_excitation(fit, A[fit.used], u[fit.used], wheel_of_row[fit.used])
    regression = Regression(A, u, wheel_of_row, run_of_row, time_of_row, hops.pop(), intervals)
    return Identification(fit, regression, geometry, tuple(r.path for r in runs), robot)
