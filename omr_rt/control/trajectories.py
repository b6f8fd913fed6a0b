"""Reference trajectories q_d(t) with analytic qdot_d(t) and qddot_d(t).

Pure functions of time t [s]; positions in m and rad. ``sample`` is
real-time safe (a handful of sin/cos and tuples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

from ..errors import TrajectoryError
from .model import AXES, Vec3

if TYPE_CHECKING:
    from ..config.schema import ControllerConfig, TrajectoryConfig



class Reference(NamedTuple):
    q: Vec3
    qdot: Vec3
    qddot: Vec3


@dataclass(frozen=True)
class Daisy:
    """Eq. (41): rho(t) = b_t (a_t + r_t cos(m w t)); x_d = cx + rho cos(w t),
    y_d = cy + rho sin(w t), phi_d = cos(w t)."""

    a_t: float
    r_t: float
    b_t: float
    m: int
    omega: float
    centre: tuple[float, float]

    def sample(self, t: float) -> Reference:
        w, mw = self.omega, self.m * self.omega
        c, s = math.cos(w * t), math.sin(w * t)
        cm, sm = math.cos(mw * t), math.sin(mw * t)
        rho = self.b_t * (self.a_t + self.r_t * cm)
        drho = -self.b_t * self.r_t * mw * sm
        ddrho = -self.b_t * self.r_t * mw * mw * cm
        x = self.centre[0] + rho * c
        y = self.centre[1] + rho * s
        dx = drho * c - rho * w * s
        dy = drho * s + rho * w * c
        ddx = ddrho * c - 2.0 * drho * w * s - rho * w * w * c
        ddy = ddrho * s + 2.0 * drho * w * c - rho * w * w * s
        return Reference((x, y, c), (dx, dy, -w * s), (ddx, ddy, -w * w * c))


@dataclass(frozen=True)
class Circle:
    """x_d = cx + R cos(w t), y_d = cy + R sin(w t), phi_d = A cos(w t)."""

    radius: float
    omega: float
    centre: tuple[float, float]
    heading_amplitude: float

    def sample(self, t: float) -> Reference:
        w, r, h = self.omega, self.radius, self.heading_amplitude
        c, s = math.cos(w * t), math.sin(w * t)
        return Reference(
            (self.centre[0] + r * c, self.centre[1] + r * s, h * c),
            (-r * w * s, r * w * c, -h * w * s),
            (-r * w * w * c, -r * w * w * s, -h * w * w * c),
        )


@dataclass(frozen=True)
class FigureEight:
    """Lemniscate of Gerono: x_d = cx + A sin(w t), y_d = cy + (A/2) sin(2 w t),
    phi_d = H sin(w t)."""

    amplitude: float
    omega: float
    centre: tuple[float, float]
    heading_amplitude: float

    def sample(self, t: float) -> Reference:
        w, a, h = self.omega, self.amplitude, self.heading_amplitude
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        return Reference(
            (self.centre[0] + a * s1, self.centre[1] + 0.5 * a * s2, h * s1),
            (a * w * c1, a * w * c2, h * w * c1),
            (-a * w * w * s1, -2.0 * a * w * w * s2, -h * w * w * s1),
        )


@dataclass(frozen=True)
class ConstantPose:
    """Regulation: q_d = pose, qdot_d = qddot_d = 0."""

    pose: Vec3

    def sample(self, t: float) -> Reference:
        return Reference(self.pose, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Hold:
    """After a trajectory ends: hold q_d(t_end) with zero velocity (the daemon's at_end = hold)."""

    inner: object
    t_end: float

    def sample(self, t: float) -> Reference:
        if t <= self.t_end:
            return self.inner.sample(t)
        return Reference(self.inner.sample(self.t_end).q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Placed:
    """``inner`` placed at ``origin`` (a pose [m, m, rad]): its positions rotated by the origin's
    heading and shifted to it, its velocities and accelerations rotated. A trajectory written from
    the origin runs from wherever ``origin`` is (``[trajectory] frame = "start"``)."""

    inner: object
    origin: Vec3

    def sample(self, t: float) -> Reference:
        r = self.inner.sample(t)
        heading = self.origin[2]
        c, s = math.cos(heading), math.sin(heading)
        (vx, vy, w), (ax, ay, alpha) = r.qdot, r.qddot
        return Reference(place(self.origin, r.q), (c * vx - s * vy, s * vx + c * vy, w),
                         (c * ax - s * ay, s * ax + c * ay, alpha))


def place(origin: Vec3, pose: Vec3) -> Vec3:
    """``pose`` [m, m, rad] given relative to ``origin``, in the frame ``origin`` is given in."""
    ox, oy, heading = origin
    x, y, phi = pose
    c, s = math.cos(heading), math.sin(heading)
    return (ox + c * x - s * y, oy + s * x + c * y, heading + phi)


NAMES = ("daisy", "circle", "figure_eight", "constant", "excitation")


def make_trajectory(cfg: TrajectoryConfig, name: str | None = None, controller: ControllerConfig | None = None):
    """The trajectory called ``name`` (default cfg.name) with its parameters from cfg; the excitation
    is sized from the ``controller`` bounds (condition (14) by construction), which it needs."""
    name = name or cfg.name
    if name == "excitation":
        from .excitation import Multisine  # it builds on Reference, defined here

        if controller is None:
            raise TypeError("the excitation trajectory is sized from the controller's bounds: pass controller")
        return Multisine.from_config(cfg.excitation, controller)
    if name == "daisy":
        d = cfg.daisy
        return Daisy(d.a_t, d.r_t, d.b_t, d.m, 2.0 * math.pi / d.period_s, d.centre)
    if name == "circle":
        c = cfg.circle
        return Circle(c.radius_m, 2.0 * math.pi / c.period_s, c.centre, c.heading_amplitude_rad)
    if name == "figure_eight":
        f = cfg.figure_eight
        return FigureEight(f.amplitude_m, 2.0 * math.pi / f.period_s, f.centre, f.heading_amplitude_rad)
    if name == "constant":
        return ConstantPose(cfg.constant.pose)
    raise TrajectoryError(f"unknown trajectory {name!r} (known: {', '.join(NAMES)})")


def check_condition_14(trajectory, controller: ControllerConfig, duration_s: float, step_s: float = 1e-3) -> None:
    """Refuse a reference whose velocity leaves [lower + Delta, upper - Delta] (eq. 14).

    Proposition 2 (and so Theorem 3) needs (14) for all t. Sampled every
    ``step_s`` over [0, duration_s]; raises :class:`TrajectoryError` naming the
    first axis, time and value that violate it.
    """
    lo, hi = controller.reference_interval
    n = int(math.ceil(duration_s / step_s))
    for k in range(n + 1):
        t = min(k * step_s, duration_s)
        v = trajectory.sample(t).qdot
        for i in range(3):
            if not lo[i] <= v[i] <= hi[i]:
                raise TrajectoryError(
                    f"reference violates condition (14) on {AXES[i]} at t = {t:.3f} s: "
                    f"qdot_d = {v[i]:.4f} outside [lower + delta, upper - delta] = [{lo[i]:.4f}, {hi[i]:.4f}]"
                )
