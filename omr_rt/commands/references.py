"""What the daemon's reference may be, decided before any frame is sent.

:class:`References` builds the limits every shaped reference keeps (condition
(14)'s interval, the command and stop limits), the built-in trajectories, and
the configured path's waypoints; it refuses a configured trajectory that
breaks (14), and starts the reference of ``[daemon] on_start`` (or
``--trajectory``) on a :class:`~omr_rt.control.motion.Motion`.

A trajectory is placed per ``[trajectory] frame``: ``start`` at the pose where
it starts (where the daemon armed, for on_start), ``world`` as written. A
placement turns its velocities, so (14) holds for the heading it is placed
at, or not: :class:`Placements` checks that (the command server does, before
it accepts a ``trajectory`` command, which it takes only at rest).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config, load_waypoints
from ..control.motion import Motion
from ..control.shaper import ShapingLimits
from ..control.trajectories import NAMES, Placed, check_condition_14, make_trajectory, place
from ..errors import TrajectoryError

CHECK_STEP_S = 1e-3


class References:
    def __init__(self, config: Config, trajectory: str | None = None):
        c, d, t = config.controller, config.daemon, config.trajectory
        self.duration_s = t.duration_s
        self.frame, self.approach = t.frame, t.approach == "shaped"
        # what it does once armed: --trajectory NAME, else on_start's choice
        self.start_name = trajectory or (t.name if d.on_start == "trajectory" else "hold")
        self.names = NAMES  # a trajectory command carries its index here
        self._limit(config)
        # Proposition 2 needs (14) over the whole reference: the configured one is refused now
        # (with the axis and time), also when the daemon only holds: it is what it would be asked to run
        for name in {t.name, self.start_name} - {"path", "hold"}:
            check_condition_14(self.trajectories[name], c, t.duration_s, CHECK_STEP_S)
        self.waypoints = load_waypoints(config) if "path" in (t.name, self.start_name) else None

    def _limit(self, config: Config) -> None:
        """What follows from [controller]: the interval of (14), the shaping limits inside it, and
        the trajectories (the excitation is sized from the bounds)."""
        c, d = config.controller, config.daemon
        self.config = config
        self.lower, self.upper = c.reference_interval
        self.commands = ShapingLimits(self.lower, self.upper, config.commands.max_acceleration,
                                      config.commands.max_jerk)
        self.stopping = ShapingLimits(self.lower, self.upper, d.stop_deceleration, d.stop_jerk)
        self.trajectories = {name: make_trajectory(config.trajectory, name, c) for name in NAMES}

    def relimit(self, controller) -> None:
        """New [controller] values (live tuning): the interval, the limits and the trajectories sized
        from the bounds follow; (14) was checked by the command server. Not for the real-time path's
        timed part (the loop calls it after a tick's write)."""
        self._limit(self.config.replace(controller=controller))

    def placement_heading(self, pose) -> float:
        """The heading [rad] a trajectory starting at ``pose`` is turned by."""
        return pose[2] if self.frame == "start" else 0.0

    def follow(self, motion: Motion, name: str, checked_heading: float | None = None) -> None:
        """Run trajectory ``name`` from the motion's present state (placed per [trajectory] frame);
        ``checked_heading``: the heading (14) was checked for, which the placement must be."""
        trajectory = self.trajectories[name]
        pose = motion.state.q
        heading = self.placement_heading(pose)
        if checked_heading is not None and abs(heading - checked_heading) > 1e-9:
            raise TrajectoryError(f"trajectory {name}: checked for heading {checked_heading:.4f} rad, "
                                  f"placed at {heading:.4f} (the robot turned meanwhile)")
        if self.frame == "start":
            trajectory = Placed(trajectory, pose)
        motion.follow(trajectory, self.duration_s, approach=self.approach)

    def begin(self, motion: Motion) -> None:
        """What the daemon does once armed: hold, the configured trajectory, or the path."""
        if self.start_name == "path":
            timed, points = self.waypoints
            if self.frame == "start":
                points = [p[:-3] + place(motion.state.q, p[-3:]) for p in points]
            motion.path(points, timed)
        elif self.start_name != "hold":
            self.follow(motion, self.start_name)

    def motion(self, period_s: float, pose) -> Motion:
        return Motion(period_s, self.commands, self.stopping, pose)


class Placements:
    """Condition (14) for a trajectory placed at any heading, from its velocities sampled once (on
    first use, per trajectory: 25 s at 1 ms is about 0.1 s) and turned by numpy (about 0.3 ms)."""

    def __init__(self, references: References):
        self.references = references
        self._velocities: dict[str, np.ndarray] = {}

    def refusal(self, name: str, heading: float) -> str | None:
        """Why trajectory ``name`` placed at ``heading`` [rad] breaks (14); None if it keeps it."""
        r = self.references
        if name not in self._velocities:
            times = np.arange(0.0, r.duration_s + CHECK_STEP_S / 2, CHECK_STEP_S)
            self._velocities[name] = np.array([r.trajectories[name].sample(float(t)).qdot for t in times])
        v = self._velocities[name]
        c, s = math.cos(heading), math.sin(heading)
        turned = np.column_stack((c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]))
        bad = (turned < np.array(r.lower) - 1e-12) | (turned > np.array(r.upper) + 1e-12)
        if not bad.any():
            return None
        k, axis = np.argwhere(bad)[0]
        return (f"trajectory {name} placed at heading {heading:.3f} rad breaks condition (14) on "
                f"{('x', 'y', 'phi')[axis]} at t = {k * CHECK_STEP_S:.3f} s")

