"""The configuration's sections of the reference: the trajectory and each trajectory's own table
(:mod:`omr_rt.config.schema` re-exports them). The choices they allow (``REFERENCE_NAMES``,
``AT_END``, ``FRAMES``, ``APPROACHES``) are named in :mod:`omr_rt.config.schema`."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..control.model import Vec3


@dataclass(frozen=True)
class DaisyConfig:
    """Eq. (41): a_t, r_t [m], b_t [-], m petals, one turn in period_s."""

    a_t: float = 1.0
    r_t: float = 0.7
    b_t: float = 0.2
    m: int = 5
    period_s: float = 25.0
    centre: tuple[float, float] = (0.5, 0.5)


@dataclass(frozen=True)
class CircleConfig:
    """A circle of radius_m, one turn in period_s; heading phi_d = heading_amplitude_rad * cos(w t)."""

    radius_m: float = 0.3
    period_s: float = 25.0
    centre: tuple[float, float] = (0.5, 0.5)
    heading_amplitude_rad: float = 0.5


@dataclass(frozen=True)
class FigureEightConfig:
    """Lemniscate of Gerono: x = cx + A sin(w t), y = cy + (A/2) sin(2 w t)."""

    amplitude_m: float = 0.5
    period_s: float = 30.0
    centre: tuple[float, float] = (0.5, 0.5)
    heading_amplitude_rad: float = 0.5


@dataclass(frozen=True)
class ConstantConfig:
    """Regulation to a fixed pose [m, m, rad]."""

    pose: Vec3 = (0.5, 0.5, 0.5)


@dataclass(frozen=True)
class PathConfig:
    """Waypoints followed through the online shaper: a CSV file of ``t,x,y,phi`` (timed: each
    reached no earlier than t [s] after the path began) or ``x,y,phi`` rows, or a JSON list of
    such lists; positions [m, m, rad] in the frame of [trajectory] frame. Relative to the config
    file's folder."""

    file: str = ""


@dataclass(frozen=True)
class ExcitationConfig:
    """The identification multisine (:mod:`omr_rt.control.excitation`): it repeats after period_s,
    its peak speed is velocity_fraction of the room condition (14) leaves; it starts at rest at
    start_pose [m, m, rad]."""

    period_s: float = 30.0
    velocity_fraction: float = 0.9
    start_pose: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TrajectoryConfig:
    name: str = "daisy"  # REFERENCE_NAMES
    duration_s: float = 25.0
    at_end: str = "hold"  # AT_END: what the daemon does after duration_s
    # FRAMES: "start" places the reference at the pose where the daemon armed (the origin of its
    # odometry frame), "world" takes its coordinates as they are in the odometry frame
    frame: str = "start"
    # APPROACHES: "shaped" enters a trajectory by a shaped move from where the robot is to its first
    # state, and starts its clock there; "none" starts it at once (the paper's reproduction, which
    # starts with that error on purpose)
    approach: str = "shaped"
    daisy: DaisyConfig = field(default_factory=DaisyConfig)
    circle: CircleConfig = field(default_factory=CircleConfig)
    figure_eight: FigureEightConfig = field(default_factory=FigureEightConfig)
    constant: ConstantConfig = field(default_factory=ConstantConfig)
    path: PathConfig = field(default_factory=PathConfig)
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
