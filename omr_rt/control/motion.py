"""The reference the controller follows, from whichever source is active.

Sources (``Motion.source``):

- ``hold``: a pose, at rest;
- ``trajectory``: an analytic reference of :mod:`omr_rt.control.trajectories`,
  on its own clock from the moment it starts; ``approach`` before it: a shaped
  move from the current state to the trajectory's first state (pose, velocity
  and acceleration), after which its clock starts;
- ``velocity``: a commanded velocity [m/s, m/s, rad/s], world frame, valid until
  its deadline (a deadman: then a stop);
- ``goal``: a commanded pose, reached and held;
- ``path``: waypoints in turn, each a goal; with times, each reached no earlier
  than its time after the path began;
- ``stop``: a deceleration to rest within the stop limits, then a hold there.

Every switch happens at a tick boundary and starts from the current reference
state, so q_d, qdot_d and qddot_d stay continuous; every shaped source keeps
condition (14) (:mod:`omr_rt.control.shaper`); an analytic trajectory is
checked against it before it is accepted. ``sample(t)`` is called once per
tick with t increasing (ticks may be skipped); it advances the shaper by the
ticks that passed. Pure and real-time safe, but for the 3-20 us of a new
target, which the daemon takes after the tick's write.
"""

from __future__ import annotations

from typing import Sequence

from .model import Vec3, rotate
from .shaper import Shaper, ShapingLimits
from .trajectories import Reference

ZERO: Vec3 = (0.0, 0.0, 0.0)


class Motion:
    def __init__(self, period_s: float, commands: ShapingLimits, stopping: ShapingLimits, pose: Vec3 = ZERO):
        self.period_s = period_s
        self.commands, self.stopping = commands, stopping
        self.t = 0.0  # time of ``state`` [s]
        self.state = Reference(tuple(pose), ZERO, ZERO)
        self.shaper = Shaper(period_s, self.state)
        self.source = "hold"
        self.target: tuple | None = tuple(pose)  # what the source aims at, for status
        self.trajectory = None
        self.trajectory_duration = 0.0
        self.trajectory_start = 0.0
        self.trajectory_end = 0.0
        self.trajectory_done = False  # an analytic trajectory has run to its end
        self.deadline = 0.0  # of a velocity command [s]
        self.waypoints: Sequence[tuple] = ()  # read in turn, never copied (a path may be long)
        self.next_waypoint = 0  # the index of the one after the present target
        self.timed = False
        self.path_start = 0.0
        self.waypoint_due = 0.0  # a timed path's waypoint: reached no earlier than this [s]

    # -- sampling ------------------------------------------------------------------------

    def sample(self, t: float) -> Reference:
        """The reference at tick time ``t`` [s] (not before the last sample's time)."""
        half = 0.5 * self.period_s
        while self.t + half < t:
            self.t += self.period_s
            self._advance()
        return self.state

    def _advance(self) -> None:
        """One tick of the active source, and the switches it makes by itself."""
        source, t = self.source, self.t
        if source == "trajectory":
            if t >= self.trajectory_end - 0.5 * self.period_s:  # its end: a stop to rest from there, then a hold
                self.trajectory_done = True
                self.state = self.trajectory.sample(self.trajectory_end - self.trajectory_start)
                self.stop()
            else:
                self.state = self.trajectory.sample(t - self.trajectory_start)
            return
        if source == "hold":
            return
        if source == "velocity" and t >= self.deadline:  # the deadman: no renewal in time
            self.stop()
        self.state = self.shaper.step()
        if not self.shaper.finished:
            return
        if self.source == "approach":  # at the trajectory's first state: its clock starts then
            self.source, self.trajectory_start = "trajectory", t - self.shaper.past_end_s
            self.trajectory_end = self.trajectory_start + self.trajectory_duration
            self.state = self.trajectory.sample(t - self.trajectory_start)
        elif self.source == "path" and self.next_waypoint < len(self.waypoints):
            self._next_waypoint()
        elif self.source in ("goal", "path", "stop"):  # arrived at rest (goals arrive with zero velocity)
            self._hold_here()

    def _hold_here(self) -> None:
        self.source, self.target = "hold", self.state.q
        self.state = Reference(self.state.q, ZERO, ZERO)
        self.shaper.restart(self.state)

    def _shaped(self, source: str, state: Reference) -> None:
        if self.source in ("hold", "trajectory"):
            self.shaper.restart(state)
        self.source = source

    # -- commands (at a tick boundary, from the current state) ------------------------------

    def hold(self) -> None:
        """Hold where the reference is; moving, it comes to rest first (a stop)."""
        if any(self.state.qdot) or any(self.state.qddot):
            self.stop()
        else:
            self._hold_here()

    def stop(self) -> None:
        """Decelerate to rest within the stop limits, then hold there."""
        self._shaped("stop", self.state)
        self.target = None
        self.shaper.velocity(ZERO, self.stopping)

    def velocity(self, velocity: Vec3, valid_s: float, body_frame: bool = False) -> Vec3:
        """Move at ``velocity`` (body frame: along the reference's heading now) for ``valid_s``
        unless renewed; returns the world-frame velocity it will keep (clamped into the interval)."""
        world = rotate(self.state.q[2], velocity) if body_frame else tuple(velocity)
        self._shaped("velocity", self.state)
        self.deadline = self.t + valid_s
        self.target = self.shaper.velocity(world, self.commands)
        return self.target

    def goal(self, pose: Vec3, relative: bool = False) -> Vec3:
        """Move to ``pose`` (odometry frame; relative: from the reference's pose, in its body frame)
        and hold there; returns the goal in the odometry frame."""
        if relative:
            x, y, phi = self.state.q
            dx, dy, dphi = rotate(phi, pose)
            pose = (x + dx, y + dy, phi + dphi)
        self._shaped("goal", self.state)
        self.target = tuple(pose)
        self.shaper.goal(self.target, self.commands)
        return self.target

    def path(self, waypoints: Sequence[tuple], timed: bool) -> None:
        """Waypoints (x, y, phi), or with ``timed`` (t, x, y, phi) with t [s] from now, in turn."""
        self._shaped("path", self.state)
        self.waypoints, self.next_waypoint, self.timed, self.path_start = waypoints, 0, timed, self.t
        self._next_waypoint()

    def _next_waypoint(self) -> None:
        point = self.waypoints[self.next_waypoint]
        self.next_waypoint += 1
        if self.timed:
            t, pose = point[0], tuple(point[1:])
            self.waypoint_due = self.path_start + t
            minimum = max(0.0, self.waypoint_due - self.t)
        else:
            pose, minimum = tuple(point), None
        self.target = pose
        self.shaper.goal(pose, self.commands, minimum_duration_s=minimum)

    def follow(self, trajectory, duration_s: float, approach: bool = True) -> None:
        """Run an analytic ``trajectory`` (its time 0 from now, or from the end of a shaped approach
        to its first state) for ``duration_s``, then stop to rest and hold."""
        self.trajectory, self.trajectory_duration, self.trajectory_done = trajectory, duration_s, False
        self.target = None
        if approach:
            first = trajectory.sample(0.0)
            self._shaped("approach", self.state)
            self.shaper.goal(first.q, self.commands, first.qdot, first.qddot)
        else:
            self.source, self.trajectory_start, self.trajectory_end = "trajectory", self.t, self.t + duration_s

    def relimit(self, commands: ShapingLimits, stopping: ShapingLimits) -> None:
        """New limits (live tuning of the bounds): a shaped source re-plans its target from the present
        state within them. (14) holds throughout if the state's velocity lies inside the new interval
        (the caller checks); an analytic trajectory or its approach must not be running."""
        self.commands, self.stopping = commands, stopping
        source = self.source
        if source == "velocity":
            self.target = self.shaper.velocity(self.target, commands)
        elif source == "goal":
            self.shaper.goal(self.target, commands)
        elif source == "path":
            minimum = max(0.0, self.waypoint_due - self.t) if self.timed else None
            self.shaper.goal(self.target, commands, minimum_duration_s=minimum)
        elif source == "stop":
            self.shaper.velocity(ZERO, stopping)

    def reframe(self, pose_now: Vec3, pose_wanted: Vec3) -> None:
        """The odometry frame moved so that ``pose_now`` reads ``pose_wanted`` (set-pose): the held
        reference moves with it. Only at rest (the daemon refuses set-pose while moving)."""
        x0, y0, p0 = pose_now
        x1, y1, p1 = pose_wanted
        turn = p1 - p0
        qx, qy, qp = self.state.q
        dx, dy, _ = rotate(turn, (qx - x0, qy - y0, 0.0))
        self.state = Reference((x1 + dx, y1 + dy, qp + turn), ZERO, ZERO)
        self._hold_here()

    @property
    def at_rest(self) -> bool:
        return self.source == "hold"
