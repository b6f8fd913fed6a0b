"""Configuration: TOML files -> frozen dataclasses, validated once at load.

Layers follow cantools' ``load_file -> load -> load_string``: only
:func:`load_file` touches the file system; :func:`from_dict` is pure, so tests
and other tools can build a config from a dict.

Every section is a dataclass; a key that is not a field is refused, every value
is type-checked, and cross-field rules (bounds, gains, Delta) are checked in
:func:`validate`. Errors are :class:`~omr_rt.errors.ConfigError` with one line
naming the section and key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ConfigError

Vec3 = tuple[float, float, float]
AXES = ("x", "y", "phi")


@dataclass(frozen=True)
class RobotConfig:
    """Physical parameters of Table 1 of the paper (SI units).

    ``wheel_angles_deg`` are the directions in which each wheel pushes, in the
    body frame, measured from the body x axis. The paper's B(phi) of eq. (2)
    corresponds to [30, -90, 150] deg, i.e. Table 1's delta_1 = pi/6 and
    delta_2 = pi/3 = pi/2 - delta_1. M and C of eq. (2) hold for three wheels
    120 deg apart, which :func:`validate` enforces.
    """

    mass_kg: float = 11.83
    wheel_inertia_kg_m2: float = 5.82e-4
    body_inertia_kg_m2: float = 0.0127
    wheel_radius_m: float = 0.0625
    wheel_distance_m: float = 0.287
    wheel_angles_deg: Vec3 = (30.0, -90.0, 150.0)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and velocity bounds of the CT (8) and BV (22) controllers.

    Gains are given either directly (``kp``, ``kd``) or, as in the paper's
    section 4, through ``omega_n`` [rad/s] and ``xi`` [-], with
    kP_i = omega_n_i^2 and kD_i = 2 xi_i omega_n_i. Bounds are in m/s (x, y)
    and rad/s (phi).
    """

    kind: str = "bv"
    omega_n: Vec3 | None = (5.0, 5.0, 5.0)
    xi: Vec3 | None = (0.85, 0.85, 0.85)
    kp: Vec3 | None = None
    kd: Vec3 | None = None
    lower_bounds: Vec3 = (-0.2, -0.2, -0.35)
    upper_bounds: Vec3 = (0.25, 0.25, 0.3)
    delta: Vec3 = (0.0125, 0.0125, 0.0125)
    lambda_: Vec3 = (1.0, 1.0, 1.0)

    @property
    def gains(self) -> tuple[Vec3, Vec3]:
        """(kP, kD) per axis, from kp/kd or from omega_n/xi."""
        if self.kp is not None and self.kd is not None:
            return self.kp, self.kd
        assert self.omega_n is not None and self.xi is not None
        kp = tuple(w * w for w in self.omega_n)
        kd = tuple(2.0 * z * w for z, w in zip(self.xi, self.omega_n))
        return kp, kd  # type: ignore[return-value]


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
class TrajectoryConfig:
    name: str = "daisy"
    duration_s: float = 25.0
    at_end: str = "hold"  # what the daemon does after duration_s: "hold" or "stop"
    daisy: DaisyConfig = field(default_factory=DaisyConfig)
    circle: CircleConfig = field(default_factory=CircleConfig)
    figure_eight: FigureEightConfig = field(default_factory=FigureEightConfig)
    constant: ConstantConfig = field(default_factory=ConstantConfig)


@dataclass(frozen=True)
class SimulationConfig:
    """Offline simulator: fixed step dt_s [s], integrator, initial state."""

    dt_s: float = 0.001
    integrator: str = "euler"
    initial_pose: Vec3 = (0.0, 0.0, 0.0)
    initial_velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantOverrides:
    """Parameters of the simulated robot where they differ from [robot].

    Unset fields take the [robot] value; set them to study model mismatch.
    """

    mass_kg: float | None = None
    wheel_inertia_kg_m2: float | None = None
    body_inertia_kg_m2: float | None = None
    wheel_radius_m: float | None = None
    wheel_distance_m: float | None = None


@dataclass(frozen=True)
class CanConfig:
    """The bus and the motor boards on it (ODrive CANSimple).

    ``interface``/``channel`` are python-can's: "socketcan"/"vcan0" on a robot,
    "localcan"/<name> where the kernel has no SocketCAN, or any other
    python-can interface. ``node_ids`` are the boards of wheels 1, 2, 3.
    ``gear_ratio`` is motor turns per wheel turn (1: direct drive).
    """

    interface: str = "localcan"
    channel: str = "omr"
    bitrate: int = 1_000_000
    node_ids: tuple[int, int, int] = (0, 1, 2)
    gear_ratio: float = 1.0
    torque_frame_bytes: int = 4  # Set_Input_Torque payload sent: 4 (f32) or 8 (zero padded)


@dataclass(frozen=True)
class FirmwareSimConfig:
    """The simulated motor boards (``firmware-sim``). Periods in s; 0 turns a message off."""

    encoder_period_s: float = 0.001
    heartbeat_period_s: float = 0.1
    watchdog_timeout_s: float = 0.1  # 0: watchdog off
    torque_limit_nm: float = 20.0  # at the motor, as ODrive's axis torque limit
    plant_step_s: float = 0.001  # internal integration step, <= encoder_period_s
    lockstep_step_s: float = 0.001  # simulated time per full set of torque commands
    encoder_cpr: int = 0  # counts per motor revolution; 0: no quantisation
    velocity_noise_rev_s: float = 0.0  # std dev of velocity estimate noise
    viscous_friction_nm_s_per_rad: float = 0.0  # at the wheel
    seed: int = 1
    faults: list[str] = field(default_factory=list)  # fault specs, as firmware-sim --fault (README)


@dataclass(frozen=True)
class DaemonConfig:
    """The control loop (``omr-rt run``). Times in s; torque at the wheel in N m."""

    rate_hz: float = 1000.0
    # FAULT when an axis's newest estimate is older; 0.1 s rides out the 30-60 ms stalls measured
    # on shared VMs, a SCHED_FIFO robot computer can run tighter (config/robot.toml)
    max_encoder_age_s: float = 0.1
    heartbeat_timeout_s: float = 0.3  # FAULT when an axis's heartbeat is older
    startup_timeout_s: float = 5.0  # wait this long for every board's heartbeat
    arming_timeout_s: float = 2.0  # and this long for closed loop
    lockstep_timeout_s: float = 2.0  # lockstep: wait this long for a tick's estimates
    torque_limit_nm: float = 15.0  # commands are clamped to +-this
    max_wheel_speed_rad_s: float = 200.0  # faster estimates are implausible: rejected
    max_inconsistent_per_s: int = 20  # FAULT above this many inconsistent estimates of a node in 1 s
    max_encoder_loss: float = 0.5  # FAULT when this fraction of ticks (over ~1 s) lacks fresh data
    sched_fifo_priority: int = 0  # 1-99 asks for SCHED_FIFO; 0 leaves SCHED_OTHER
    cpu_affinity: list[int] = field(default_factory=list)  # e.g. [1]; empty: any CPU
    lock_memory: bool = False  # mlockall
    timer_slack_ns: int = 1000
    spin_s: float = 0.0  # sleep to this long before each deadline, then spin (handling frames as they arrive)
    freeze_gc: bool = True  # no garbage collection inside the running loop
    status_interval_s: float = 5.0  # systemd STATUS= updates


@dataclass(frozen=True)
class LoggingConfig:
    """MCAP logging of all traffic, off the real-time path."""

    enabled: bool = True
    folder: str = "logs"
    chunk_interval_s: float = 1.0  # a crash loses at most about this much
    rotate_bytes: int = 0  # start a new file past this size; 0: never
    rotate_s: float = 0.0  # start a new file after this long; 0: never
    on_failure: str = "continue"  # the log cannot be written (disk full): "continue" controlling, or "stop"


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    plant: PlantOverrides = field(default_factory=PlantOverrides)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    can: CanConfig = field(default_factory=CanConfig)
    firmware_sim: FirmwareSimConfig = field(default_factory=FirmwareSimConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    source: str = "<defaults>"
    text: str = ""  # the TOML it was loaded from, for the log

    def plant_robot(self) -> RobotConfig:
        """The robot the plant simulates: [robot] with [plant] overrides."""
        changes = {k: v for k, v in dataclasses.asdict(self.plant).items() if v is not None}
        return dataclasses.replace(self.robot, **changes)

    def replace(self, **sections) -> "Config":
        return dataclasses.replace(self, **sections)


# --- loading -----------------------------------------------------------------

# TOML keys that are Python keywords are spelled without the underscore.
_KEY_ALIASES = {"lambda": "lambda_"}


def _convert(where: str, hint, value):
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        inner = [a for a in args if a is not type(None)]
        if value is None:
            return None
        return _convert(where, inner[0], value)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return _build(where, hint, value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} numbers, got {value!r}")
        return tuple(_convert(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        return [_convert(f"{where}[{i}]", args[0], v) for i, v in enumerate(value)]
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {hint!r} at {where}")  # a programming error


def _build(where: str, cls: type, table: dict):
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.name not in ("source", "text")}
    kwargs = {}
    for key, value in table.items():
        name = _KEY_ALIASES.get(key, key)
        if name not in names:
            known = ", ".join(sorted(k.rstrip("_") for k in names))
            raise ConfigError(f"[{where}] unknown key '{key}' (known: {known})")
        kwargs[name] = _convert(f"{where}.{key}" if where else key, hints[name], value)
    return cls(**kwargs)


def from_dict(data: dict, source: str = "<dict>") -> Config:
    """Build and validate a :class:`Config` from parsed TOML (pure)."""
    known = {f.name for f in dataclasses.fields(Config) if f.name not in ("source", "text")}
    for key in data:
        if key not in known:
            raise ConfigError(f"{source}: unknown section [{key}] (known: {', '.join(sorted(known))})")
    try:
        config = dataclasses.replace(_build("", Config, data), source=source)
        validate(config)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return config


def load_string(text: str, source: str = "<string>") -> Config:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    return dataclasses.replace(from_dict(data, source), text=text)


def load_file(path: str | Path) -> Config:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read config {path}: not UTF-8 text") from exc
    return load_string(text, str(path))


def default_path() -> Path:
    """config/omr.toml of the source tree, else the built-in defaults."""
    return Path(__file__).resolve().parent.parent / "config" / "omr.toml"


def load(path: str | Path | None) -> Config:
    """Load ``path``, or the project's default config when it is None."""
    if path is not None:
        return load_file(path)
    default = default_path()
    if default.is_file():
        return load_file(default)
    return from_dict({}, "<defaults>")


# --- validation ----------------------------------------------------------------


def _positive(where: str, values) -> None:
    for axis, v in zip(AXES, values):
        if not v > 0:
            raise ConfigError(f"{where}: must be > 0 on every axis, got {v!r} on {axis}")


def validate(config: Config) -> None:
    """Cross-field checks; raises ConfigError with one line on the first problem."""
    for name, robot in (("robot", config.robot), ("plant", config.plant_robot())):
        for key in ("mass_kg", "wheel_inertia_kg_m2", "body_inertia_kg_m2", "wheel_radius_m", "wheel_distance_m"):
            if not getattr(robot, key) > 0:
                raise ConfigError(f"[{name}] {key} must be > 0, got {getattr(robot, key)!r}")
    angles = sorted(a % 360.0 for a in config.robot.wheel_angles_deg)
    gaps = [angles[1] - angles[0], angles[2] - angles[1], 360.0 - angles[2] + angles[0]]
    if any(abs(g - 120.0) > 1e-6 for g in gaps):
        raise ConfigError(
            f"[robot] wheel_angles_deg {list(config.robot.wheel_angles_deg)}: M and C of eq. (2) "
            "need three wheels 120 deg apart"
        )
    c = config.controller
    if c.kind not in ("bv", "ct"):
        raise ConfigError(f"[controller] kind must be 'bv' or 'ct', got {c.kind!r}")
    if (c.kp is None) != (c.kd is None):
        raise ConfigError("[controller] give both kp and kd, or neither (then omega_n and xi)")
    if c.kp is None and (c.omega_n is None or c.xi is None):
        raise ConfigError("[controller] needs kp and kd, or omega_n and xi")
    kp, kd = c.gains
    _positive("[controller] kp", kp)
    _positive("[controller] kd", kd)
    _positive("[controller] delta", c.delta)
    _positive("[controller] lambda", c.lambda_)
    for axis, lo, hi, d in zip(AXES, c.lower_bounds, c.upper_bounds, c.delta):
        if not lo < 0 < hi:
            raise ConfigError(
                f"[controller] bounds on {axis}: need lower < 0 < upper (eq. 3), got [{lo}, {hi}]"
            )
        if not lo + d < hi - d:
            raise ConfigError(
                f"[controller] bounds on {axis}: lower + delta ({lo + d}) must be below "
                f"upper - delta ({hi - d})"
            )
        if not (lo + d <= 0 <= hi - d):
            raise ConfigError(
                f"[controller] bounds on {axis}: zero velocity must lie in the dead zone "
                f"[lower + delta, upper - delta] = [{lo + d}, {hi - d}] so that qdot f(qdot) <= 0"
            )
    t = config.trajectory
    if t.name not in ("daisy", "circle", "figure_eight", "constant"):
        raise ConfigError(
            f"[trajectory] name must be one of daisy, circle, figure_eight, constant; got {t.name!r}"
        )
    if not t.duration_s > 0:
        raise ConfigError(f"[trajectory] duration_s must be > 0, got {t.duration_s}")
    if t.at_end not in ("hold", "stop"):
        raise ConfigError(f"[trajectory] at_end must be 'hold' or 'stop', got {t.at_end!r}")
    for key in ("daisy", "circle", "figure_eight"):
        if not getattr(t, key).period_s > 0:
            raise ConfigError(f"[trajectory.{key}] period_s must be > 0")
    s = config.simulation
    if not 0 < s.dt_s <= 0.1:
        raise ConfigError(f"[simulation] dt_s must be in (0, 0.1] s, got {s.dt_s}")
    if s.integrator not in ("euler", "rk4"):
        raise ConfigError(f"[simulation] integrator must be 'euler' or 'rk4', got {s.integrator!r}")
    _validate_can(config)


def _validate_can(config: Config) -> None:
    c = config.can
    if len(set(c.node_ids)) != 3 or not all(0 <= n <= 0x3F for n in c.node_ids):
        raise ConfigError(f"[can] node_ids must be three different ids in 0..63, got {list(c.node_ids)}")
    if not c.gear_ratio > 0:
        raise ConfigError(f"[can] gear_ratio must be > 0, got {c.gear_ratio}")
    if not 10_000 <= c.bitrate <= 1_000_000:
        raise ConfigError(f"[can] bitrate must be in 10000..1000000 bit/s (classical CAN), got {c.bitrate}")
    if c.torque_frame_bytes not in (4, 8):
        raise ConfigError(f"[can] torque_frame_bytes must be 4 or 8, got {c.torque_frame_bytes}")
    f = config.firmware_sim
    for key in ("encoder_period_s", "heartbeat_period_s", "watchdog_timeout_s", "velocity_noise_rev_s",
                "viscous_friction_nm_s_per_rad"):
        if getattr(f, key) < 0:
            raise ConfigError(f"[firmware_sim] {key} must be >= 0, got {getattr(f, key)}")
    for key in ("torque_limit_nm", "plant_step_s", "lockstep_step_s"):
        if not getattr(f, key) > 0:
            raise ConfigError(f"[firmware_sim] {key} must be > 0, got {getattr(f, key)}")
    if f.encoder_period_s and f.plant_step_s > f.encoder_period_s + 1e-12:
        raise ConfigError("[firmware_sim] plant_step_s must not exceed encoder_period_s")
    if f.encoder_cpr < 0:
        raise ConfigError(f"[firmware_sim] encoder_cpr must be >= 0, got {f.encoder_cpr}")
    d = config.daemon
    if not 1.0 <= d.rate_hz <= 10_000.0:
        raise ConfigError(f"[daemon] rate_hz must be in 1..10000, got {d.rate_hz}")
    for key in ("max_encoder_age_s", "heartbeat_timeout_s", "startup_timeout_s", "arming_timeout_s",
                "lockstep_timeout_s", "torque_limit_nm", "status_interval_s", "max_wheel_speed_rad_s",
                "max_inconsistent_per_s"):
        if not getattr(d, key) > 0:
            raise ConfigError(f"[daemon] {key} must be > 0, got {getattr(d, key)}")
    if not 0 <= d.sched_fifo_priority <= 99:
        raise ConfigError(f"[daemon] sched_fifo_priority must be 0 (off) or 1..99, got {d.sched_fifo_priority}")
    if d.spin_s < 0 or d.spin_s >= 1.0 / d.rate_hz:
        raise ConfigError(f"[daemon] spin_s must be >= 0 and below one period, got {d.spin_s}")
    if d.max_inconsistent_per_s > 255:  # the hardware layer keeps the last 256 times
        raise ConfigError(f"[daemon] max_inconsistent_per_s must be at most 255, got {d.max_inconsistent_per_s}")
    if not 0 < d.max_encoder_loss <= 1:
        raise ConfigError(f"[daemon] max_encoder_loss is a fraction in (0, 1], got {d.max_encoder_loss}")
    if d.timer_slack_ns < 1:
        raise ConfigError(f"[daemon] timer_slack_ns must be >= 1, got {d.timer_slack_ns}")
    if d.max_encoder_age_s < 1.0 / d.rate_hz:
        raise ConfigError("[daemon] max_encoder_age_s must be at least one period")
    from .budget import MAX_LOAD, bus_budget

    budget = bus_budget(config)
    if budget.load > MAX_LOAD:
        raise ConfigError(f"[can] the bus cannot carry this: {budget.describe()}; lower [daemon] rate_hz, "
                          "raise [can] bitrate, or send 4-byte torque frames")
    lg = config.logging
    if lg.on_failure not in ("continue", "stop"):
        raise ConfigError(f"[logging] on_failure must be 'continue' or 'stop', got {lg.on_failure!r}")
    if not lg.chunk_interval_s > 0 or lg.rotate_bytes < 0 or lg.rotate_s < 0:
        raise ConfigError("[logging] chunk_interval_s must be > 0; rotate_bytes and rotate_s >= 0")
