"""The configuration's schema: one frozen dataclass per TOML section, SI units in the key names.

Every choice a key allows is named once here (``CONTROLLER_KINDS``, ...), and
the command line offers the same sets. Rules across fields are in
:mod:`omr_rt.config.checks`; reading TOML is :mod:`omr_rt.config.loader`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..control.integration import INTEGRATORS
from ..control.model import AXES, Vec3
from ..control.trajectories import NAMES as TRAJECTORY_NAMES
from .schema_boards import PREFLIGHT, TELEMETRY_MODES, BoardsConfig, PowerConfig, SafetyConfig  # noqa: F401
from .schema_trajectory import (CircleConfig, ConstantConfig, DaisyConfig, ExcitationConfig,  # noqa: F401
                                FigureEightConfig, PathConfig, TrajectoryConfig)


CONTROLLER_KINDS = ("bv", "ct")
INTEGRATOR_NAMES = tuple(INTEGRATORS)
AT_END = ("hold", "stop")  # what the daemon does after [trajectory] duration_s
FRAMES = ("start", "world")  # where a trajectory is placed
APPROACHES = ("shaped", "none")
REFERENCE_NAMES = TRAJECTORY_NAMES + ("path",)  # [trajectory] name: an analytic trajectory, or waypoints
ON_FAULT = ("exit", "latch")
FRAMES_OF_VELOCITY = ("body", "world")
ON_START = ("hold", "trajectory")
TICKS = ("phase_locked", "fixed")
ON_LOG_FAILURE = ("continue", "stop")
LOG_ENCODINGS = ("cdr", "json")  # ROS 2 CDR (binary, a fifth of JSON's size), or JSON for mcap cat
TORQUE_FRAME_BYTES = (4, 8)


@dataclass(frozen=True)
class RobotConfig:
    """Physical parameters of Table 1 of the paper (SI units).

    ``wheel_angles_deg`` are the directions in which each wheel pushes, in the
    body frame, measured from the body x axis. The paper's B(phi) of eq. (2)
    corresponds to [30, -90, 150] deg, i.e. Table 1's delta_1 = pi/6 and
    delta_2 = pi/3 = pi/2 - delta_1. M and C of eq. (2) hold for three wheels
    120 deg apart, which :func:`validate` enforces.

    Wheel friction per wheel (1, 2, 3), viscous [N m s/rad] and Coulomb [N m]
    (:mod:`omr_rt.control.friction`), is zero as in the paper; given (say by
    ``omr-rt identify --write-config``), the controller cancels it.
    """

    mass_kg: float = 11.83
    wheel_inertia_kg_m2: float = 5.82e-4
    body_inertia_kg_m2: float = 0.0127
    wheel_radius_m: float = 0.0625
    wheel_distance_m: float = 0.287
    wheel_angles_deg: Vec3 = (30.0, -90.0, 150.0)
    viscous_friction_nm_s_per_rad: Vec3 = (0.0, 0.0, 0.0)
    coulomb_friction_nm: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and velocity bounds of the CT (8) and BV (22) controllers.

    Gains are given either directly (``kp``, ``kd``) or, as in the paper's
    section 4, through ``omega_n`` [rad/s] and ``xi`` [-], with
    kP_i = omega_n_i^2 and kD_i = 2 xi_i omega_n_i. Bounds are in m/s (x, y)
    and rad/s (phi).
    """

    kind: str = "bv"  # CONTROLLER_KINDS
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

    @property
    def reference_interval(self) -> tuple[Vec3, Vec3]:
        """Condition (14)'s interval [lower + Delta, upper - Delta] per axis, as (lows, highs)
        [m/s, m/s, rad/s]: where every reference velocity must stay (Proposition 2)."""
        lows = tuple(lo + d for lo, d in zip(self.lower_bounds, self.delta))
        highs = tuple(hi - d for hi, d in zip(self.upper_bounds, self.delta))
        return lows, highs  # type: ignore[return-value]


@dataclass(frozen=True)
class SimulationConfig:
    """Offline simulator: fixed step dt_s [s], integrator, initial state."""

    dt_s: float = 0.001
    integrator: str = "euler"  # INTEGRATOR_NAMES
    initial_pose: Vec3 = (0.0, 0.0, 0.0)
    initial_velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantOverrides:
    """Parameters of the simulated robot where they differ from [robot].

    Unset fields take the [robot] value; set them to study model mismatch (a
    payload, friction the controller's model leaves out).
    """

    mass_kg: float | None = None
    wheel_inertia_kg_m2: float | None = None
    body_inertia_kg_m2: float | None = None
    wheel_radius_m: float | None = None
    wheel_distance_m: float | None = None
    viscous_friction_nm_s_per_rad: Vec3 | None = None
    coulomb_friction_nm: Vec3 | None = None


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
    # per wheel: 1 when positive motor rotation pushes the wheel along its wheel_angles_deg direction,
    # -1 for a motor mounted the other way round (omr-rt check-wheels finds it)
    wheel_directions: tuple[int, int, int] = (1, 1, 1)


@dataclass(frozen=True)
class FirmwareSimConfig:
    """The simulated motor boards (``firmware-sim``); they send at the [boards] periods."""

    watchdog_timeout_s: float = 0.1  # 0: watchdog off
    torque_limit_nm: float = 20.0  # at the motor, as ODrive's axis torque limit
    plant_step_s: float = 0.001  # internal integration step, <= encoder_period_s
    lockstep_step_s: float = 0.001  # simulated time per full set of torque commands
    encoder_cpr: int = 0  # counts per motor revolution; 0: no quantisation
    velocity_noise_rev_s: float = 0.0  # std dev of velocity estimate noise
    seed: int = 1
    faults: list[str] = field(default_factory=list)  # fault specs, as firmware-sim --fault (README)
    # the boards' own 1 ms clock, free-running as real boards' are: drift against the host's [ppm], and
    # (set) a start on whole milliseconds of the host's monotonic clock plus phase_s [s], as the daemon's
    # fixed ticks start, so that a test sets the phase between the two; unset: wherever it starts
    clock_drift_ppm: float = 0.0
    phase_s: float | None = None
    # the boards are hardware of their own: real time for their loop too, where the system allows it,
    # off the daemon's loop CPU ([-2]: the one before the last), below the loop's priority
    sched_fifo_priority: int = 40
    cpu_affinity: list[int] = field(default_factory=lambda: [-2])
    spin_s: float = 0.0002  # sleep to this long before each 1 ms tick, then spin: a board's timer is exact
    # the simulated robot's wiring: the board on each wheel (empty: [can] node_ids) and, per wheel,
    # -1 for a motor mounted the other way round; a miswired robot for omr-rt check-wheels
    wheel_nodes: list[int] = field(default_factory=list)
    motor_directions: tuple[int, int, int] = (1, 1, 1)
    wheels_in_air: bool = False  # the robot lifted: each wheel turns alone (bring-up), not the robot
    firmware_version: str = "0.6.10"  # what Get_Version reports
    hardware_version: str = "5.2.0"
    power: PowerConfig = field(default_factory=PowerConfig)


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
    # real time as ros2_control's controller manager sets it up, each step tried and, where the system
    # refuses (no CAP_SYS_NICE, one CPU, a container), a warning: SCHED_FIFO (0: SCHED_OTHER), the loop
    # pinned (negative: from the end, [-1] the last CPU; []: any), its memory locked, sleep-then-spin
    sched_fifo_priority: int = 50
    cpu_affinity: list[int] = field(default_factory=lambda: [-1])
    lock_memory: bool = True  # mlockall
    timer_slack_ns: int = 1000
    spin_s: float = 0.0003  # sleep to this long before each deadline, then spin (handling frames as they arrive)
    # TICKS: "phase_locked" places each deadline phase_guard_s after the last board's estimate is due
    # (falling back to a fixed period while the estimates have no stable phase); "fixed": a fixed period
    tick: str = "phase_locked"
    phase_guard_s: float = 60e-6
    phase_wait_s: float = 200e-6  # phase_locked: how long past its deadline a tick waits for a late estimate
    freeze_gc: bool = True  # no garbage collection inside the running loop
    status_interval_s: float = 5.0  # systemd STATUS= updates
    # what an armed daemon does (ON_START): "hold" the pose where it armed until told otherwise, or
    # run the configured "trajectory"; `omr-rt run --trajectory NAME` runs NAME whatever this says
    on_start: str = "hold"
    # a controlled stop (SIGTERM/SIGINT, the end of the reference, a logging failure): the reference
    # decelerates to rest within these limits [m/s^2, m/s^2, rad/s^2] and [m/s^3, m/s^3, rad/s^3];
    # zero torque and IDLE follow once every |qdot| is below rest_velocity, or after stop_timeout_s
    stop_deceleration: Vec3 = (0.5, 0.5, 1.0)
    stop_jerk: Vec3 = (5.0, 5.0, 10.0)
    rest_velocity: Vec3 = (0.01, 0.01, 0.02)
    stop_timeout_s: float = 3.0
    # transient send errors (SocketCAN's "No buffer space available") are retried within the tick;
    # sends failing for longer than max_send_failure_s are a FAULT
    send_retries: int = 2
    max_send_failure_s: float = 0.02
    safe_stop_retry_s: float = 1.0  # the stop's own frames are retried this long
    estop_on_fault: bool = False  # an immediate stop also sends Estop to every board
    # ON_FAULT: after a FAULT's immediate stop, "exit" with code 3 (the unit does not restart it), or
    # "latch": stay up, disarmed, until `omr-rt send clear-fault` (or SIGTERM: exit 3)
    on_fault: str = "exit"


@dataclass(frozen=True)
class CommandsConfig:
    """The command interface: one JSON object per line on a Unix stream socket (see the README).

    ``socket`` "" means $RUNTIME_DIRECTORY/cmd.sock (systemd's RuntimeDirectory=), else
    $XDG_RUNTIME_DIR/omr-rt/cmd.sock, else /tmp/omr-rt-<uid>/cmd.sock. Every command is
    shaped into a reference within condition (14) and these limits (world frame).
    """

    enabled: bool = True
    socket: str = ""
    group: str = "omr-rt"  # the socket is mode 0660 for this group, where it exists
    timeout_s: float = 0.5  # a velocity command holds this long unless renewed (the deadman)
    max_acceleration: Vec3 = (0.5, 0.5, 1.0)  # m/s^2, m/s^2, rad/s^2
    max_jerk: Vec3 = (5.0, 5.0, 10.0)  # m/s^3, m/s^3, rad/s^3
    max_rate_hz: float = 200.0  # commands a second per client; more are refused and counted
    status_rate_hz: float = 20.0  # how often the loop tells the command server its state


@dataclass(frozen=True)
class LoggingConfig:
    """MCAP logging of all traffic, off the real-time path."""

    enabled: bool = True
    folder: str = "logs"
    chunk_interval_s: float = 1.0  # a crash loses at most about this much
    rotate_bytes: int = 0  # start a new file past this size; 0: never
    rotate_s: float = 0.0  # start a new file after this long; 0: never
    on_failure: str = "continue"  # ON_LOG_FAILURE: the log cannot be written (disk full): go on, or stop
    encoding: str = "cdr"  # LOG_ENCODINGS
    keep_bytes: int = 0  # remove the oldest finished files past this total; 0: keep all
    keep_days: float = 0.0  # remove finished files older than this; 0: keep all


@dataclass(frozen=True)
class LiveConfig:
    """The live view (``omr-rt run --live``): a Foxglove WebSocket server (foxglove-sdk) in a process of
    its own, fed by the logger, never by the loop. Loopback unless ``host`` says otherwise (the
    protocol has no authentication: TLS through ``tls_cert``/``tls_key``, or an SSH tunnel)."""

    enabled: bool = False
    host: str = "127.0.0.1"
    port: int = 8765  # Foxglove's default connection
    rate_hz: float = 50.0  # /omr/state, /omr/timing and the 3D views at most this often (the log keeps every tick)
    accept_commands: bool = False  # teleop (/omr/cmd_vel, /omr/goal), the action services, setting parameters
    tls_cert: str = ""  # PEM files; with both, the server speaks wss:// only
    tls_key: str = ""
    client_backlog: int = 1024  # messages queued per client; past it the SDK drops the oldest
    path_length: int = 500  # poses in each drawn path (at 10 Hz: 50 s)


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    plant: PlantOverrides = field(default_factory=PlantOverrides)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    can: CanConfig = field(default_factory=CanConfig)
    boards: BoardsConfig = field(default_factory=BoardsConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    firmware_sim: FirmwareSimConfig = field(default_factory=FirmwareSimConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    commands: CommandsConfig = field(default_factory=CommandsConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    live: LiveConfig = field(default_factory=LiveConfig)
    source: str = "<defaults>"
    text: str = ""  # the TOML it was loaded from, for the log
    warnings: tuple[str, ...] = ()  # keys read from where they used to be (see loader.MOVED)

    def plant_robot(self) -> RobotConfig:
        """The robot the plant simulates: [robot] with [plant] overrides."""
        changes = {k: v for k, v in dataclasses.asdict(self.plant).items() if v is not None}
        return dataclasses.replace(self.robot, **changes)

    def replace(self, **sections) -> "Config":
        return dataclasses.replace(self, **sections)


SECTIONS = tuple(f.name for f in dataclasses.fields(Config) if f.name not in ("source", "text", "warnings"))
