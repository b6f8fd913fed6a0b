"""An excitation reference for model identification: a multisine in x, y and phi.

Each axis i is a sum of cosines at harmonics n of f0 = 1 / period_s, starting
at rest at ``start``:

    q_d,i(t)     = start_i + sum_k s_k A_ik (1 - cos(w_ik t)),   w_ik = 2 pi n_ik / period_s
    qdot_d,i(t)  = sum_k s_k A_ik w_ik sin(w_ik t)
    qddot_d,i(t) = sum_k s_k A_ik w_ik^2 cos(w_ik t)

with signs s_k = +-1 alternating (a lower crest factor than all +). The
harmonics differ between the axes, so over a period the axes are orthogonal,
and each moves at several frequencies: inertia (the accelerations), viscous
friction (the speeds) and Coulomb friction (the many sign changes of each
wheel's speed) are all excited, and so is the coupling phidot v of eq. (1)'s
C term that separates the mass from the wheel inertia.

Condition (14) holds by construction: |qdot_d,i| <= sum_k A_ik w_ik, and every
component gets the same speed amplitude A_ik w_ik = fraction room_i / n_i, with
room_i = min(-(lower_i + delta_i), upper_i - delta_i), the speed the dead zone
of eq. (11) allows in both directions. After a whole period the reference is
back at ``start`` at rest. Pure: ``sample`` is real-time safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import TrajectoryError
from .model import AXES, Vec3
from .trajectories import Reference

if TYPE_CHECKING:
    from ..config.schema import ControllerConfig, ExcitationConfig

# harmonics of 1/period_s per axis (x, y, phi): distinct, so the axes do not correlate over a period;
# up to 23/period_s (0.77 Hz at 30 s), below the closed loop's omega_n of 5 rad/s
HARMONICS = ((2, 5, 11, 17), (3, 7, 13, 19), (4, 9, 15, 23))


def speed_room(controller: ControllerConfig) -> Vec3:
    """Per axis, the largest |qdot_d| that condition (14) allows both ways [m/s, m/s, rad/s]."""
    lows, highs = controller.reference_interval
    return tuple(min(-lo, hi) for lo, hi in zip(lows, highs))  # type: ignore[return-value]


@dataclass(frozen=True)
class Multisine:
    """Per axis ((signed amplitude A s [m or rad], omega [rad/s]), ...) around ``start``."""

    start: Vec3
    components: tuple[tuple[tuple[float, float], ...], ...]

    @classmethod
    def from_config(cls, cfg: ExcitationConfig, controller: ControllerConfig) -> "Multisine":
        rooms = speed_room(controller)
        axes = []
        for axis, room, harmonics in zip(AXES, rooms, HARMONICS):
            if not room > 0:
                raise TrajectoryError(f"[trajectory.excitation] no room for motion on {axis}: "
                                      "[lower + delta, upper - delta] must hold zero inside")
            speed = cfg.velocity_fraction * room / len(harmonics)  # A w of each component
            omegas = [2.0 * math.pi * n / cfg.period_s for n in harmonics]
            axes.append(tuple(((-1.0) ** k * speed / w, w) for k, w in enumerate(omegas)))
        return cls(tuple(cfg.start_pose), tuple(axes))  # type: ignore[arg-type]

    def peak_speed(self) -> Vec3:
        """sum_k A_k w_k per axis: the bound on |qdot_d| that makes (14) hold."""
        return tuple(sum(abs(a) * w for a, w in axis) for axis in self.components)  # type: ignore[return-value]

    def sample(self, t: float) -> Reference:
        q, v, a = [], [], []
        for start, axis in zip(self.start, self.components):
            pos, vel, acc = start, 0.0, 0.0
            for amplitude, w in axis:
                c, s = math.cos(w * t), math.sin(w * t)
                pos += amplitude * (1.0 - c)
                vel += amplitude * w * s
                acc += amplitude * w * w * c
            q.append(pos)
            v.append(vel)
            a.append(acc)
        return Reference(tuple(q), tuple(v), tuple(a))  # type: ignore[arg-type]
