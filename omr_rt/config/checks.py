"""Rules across the fields of a configuration, one function per section.

Each raises :class:`~omr_rt.errors.ConfigError` with one line naming the
section and key of the first problem. :func:`validate` runs them all;
:func:`bus_flows` says what the configuration puts on the CAN bus.
"""

from __future__ import annotations

from ..canbus.budget import MAX_LOAD, Budget, Flow, bus_budget
from ..errors import ConfigError
from .schema import (APPROACHES, AT_END, AXES, CONTROLLER_KINDS, FRAMES, INTEGRATOR_NAMES, LOG_ENCODINGS, ON_FAULT,
                     ON_LOG_FAILURE, ON_START, PREFLIGHT, REFERENCE_NAMES, TELEMETRY_MODES, TICKS, TORQUE_FRAME_BYTES,
                     Config)
from ..canbus.cansimple import TELEMETRY

TELEMETRY_MESSAGES = len(TELEMETRY)  # per board: errors, Iq, temperatures, bus V and A, torques, powers


def _one_of(where: str, value, choices) -> None:
    if value not in choices:
        raise ConfigError(f"{where} must be one of {', '.join(map(str, choices))}; got {value!r}")


def _positive(where: str, obj, keys) -> None:
    for key in keys:
        if not getattr(obj, key) > 0:
            raise ConfigError(f"{where} {key} must be > 0, got {getattr(obj, key)!r}")


def _non_negative(where: str, obj, keys) -> None:
    for key in keys:
        if getattr(obj, key) < 0:
            raise ConfigError(f"{where} {key} must be >= 0, got {getattr(obj, key)!r}")


def _positive_per_axis(where: str, values) -> None:
    for axis, v in zip(AXES, values):
        if not v > 0:
            raise ConfigError(f"{where}: must be > 0 on every axis, got {v!r} on {axis}")


def check_robot(config: Config) -> None:
    for name, robot in (("robot", config.robot), ("plant", config.plant_robot())):
        _positive(f"[{name}]", robot, ("mass_kg", "wheel_inertia_kg_m2", "body_inertia_kg_m2", "wheel_radius_m",
                                       "wheel_distance_m"))
        for key in ("viscous_friction_nm_s_per_rad", "coulomb_friction_nm"):
            for wheel, value in enumerate(getattr(robot, key), 1):
                if value < 0:
                    raise ConfigError(f"[{name}] {key}: must be >= 0 on every wheel, got {value!r} on wheel {wheel}")
    angles = sorted(a % 360.0 for a in config.robot.wheel_angles_deg)
    gaps = [angles[1] - angles[0], angles[2] - angles[1], 360.0 - angles[2] + angles[0]]
    if any(abs(g - 120.0) > 1e-6 for g in gaps):
        raise ConfigError(f"[robot] wheel_angles_deg {list(config.robot.wheel_angles_deg)}: M and C of eq. (2) "
                          "need three wheels 120 deg apart")


def check_controller(config: Config) -> None:
    c = config.controller
    _one_of("[controller] kind", c.kind, CONTROLLER_KINDS)
    if (c.kp is None) != (c.kd is None):
        raise ConfigError("[controller] give both kp and kd, or neither (then omega_n and xi)")
    if c.kp is None and (c.omega_n is None or c.xi is None):
        raise ConfigError("[controller] needs kp and kd, or omega_n and xi")
    kp, kd = c.gains
    _positive_per_axis("[controller] kp", kp)
    _positive_per_axis("[controller] kd", kd)
    _positive_per_axis("[controller] delta", c.delta)
    _positive_per_axis("[controller] lambda", c.lambda_)
    for axis, lo, hi, d in zip(AXES, c.lower_bounds, c.upper_bounds, c.delta):
        if not lo < 0 < hi:
            raise ConfigError(f"[controller] bounds on {axis}: need lower < 0 < upper (eq. 3), got [{lo}, {hi}]")
        if not lo + d < hi - d:
            raise ConfigError(f"[controller] bounds on {axis}: lower + delta ({lo + d}) must be below "
                              f"upper - delta ({hi - d})")
        if not lo + d <= 0 <= hi - d:
            raise ConfigError(f"[controller] bounds on {axis}: zero velocity must lie in the dead zone "
                              f"[lower + delta, upper - delta] = [{lo + d}, {hi - d}] so that qdot f(qdot) <= 0")


def check_trajectory(config: Config) -> None:
    t = config.trajectory
    _one_of("[trajectory] name", t.name, REFERENCE_NAMES)
    _positive("[trajectory]", t, ("duration_s",))
    _one_of("[trajectory] at_end", t.at_end, AT_END)
    _one_of("[trajectory] frame", t.frame, FRAMES)
    _one_of("[trajectory] approach", t.approach, APPROACHES)
    if t.name == "path" and not t.path.file:
        raise ConfigError("[trajectory] name = \"path\" needs [trajectory.path] file")
    for key in ("daisy", "circle", "figure_eight", "excitation"):
        _positive(f"[trajectory.{key}]", getattr(t, key), ("period_s",))
    if not 0 < t.excitation.velocity_fraction <= 1:
        raise ConfigError(f"[trajectory.excitation] velocity_fraction must be in (0, 1], "
                          f"got {t.excitation.velocity_fraction}")


def check_simulation(config: Config) -> None:
    s = config.simulation
    if not 0 < s.dt_s <= 0.1:
        raise ConfigError(f"[simulation] dt_s must be in (0, 0.1] s, got {s.dt_s}")
    _one_of("[simulation] integrator", s.integrator, INTEGRATOR_NAMES)


def check_can(config: Config) -> None:
    c = config.can
    if len(set(c.node_ids)) != 3 or not all(0 <= n <= 0x3F for n in c.node_ids):
        raise ConfigError(f"[can] node_ids must be three different ids in 0..63, got {list(c.node_ids)}")
    _positive("[can]", c, ("gear_ratio",))
    if not 10_000 <= c.bitrate <= 1_000_000:
        raise ConfigError(f"[can] bitrate must be in 10000..1000000 bit/s (classical CAN), got {c.bitrate}")
    _one_of("[can] torque_frame_bytes", c.torque_frame_bytes, TORQUE_FRAME_BYTES)
    _directions("[can] wheel_directions", c.wheel_directions)


def _directions(where: str, values) -> None:
    if any(v not in (1, -1) for v in values):
        raise ConfigError(f"{where} must be 1 or -1 per wheel, got {list(values)}")


def parse_version(text: str) -> tuple[int, int, int]:
    """"0.6.10" -> (0, 6, 10); ConfigError otherwise."""
    parts = text.split(".")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        raise ConfigError(f"a version is three numbers a.b.c, got {text!r}")
    return tuple(int(p) for p in parts)  # type: ignore[return-value]


def check_boards(config: Config) -> None:
    b = config.boards
    _non_negative("[boards]", b, ("encoder_period_s", "heartbeat_period_s", "watchdog_timeout_s",
                                  "telemetry_rate_hz"))
    _one_of("[boards] telemetry", b.telemetry, TELEMETRY_MODES)
    _one_of("[boards] preflight", b.preflight, PREFLIGHT)
    if not 0 <= b.preflight_window_s <= 10:
        raise ConfigError(f"[boards] preflight_window_s must be in 0..10 s, got {b.preflight_window_s}")
    if b.telemetry_rate_hz > 1000:
        raise ConfigError(f"[boards] telemetry_rate_hz must be at most 1000 (the boards' 1 ms tick), "
                          f"got {b.telemetry_rate_hz}")


def check_safety(config: Config) -> None:
    s = config.safety
    _non_negative("[safety]", s, ("bus_voltage_warn_v", "bus_voltage_stop_v", "fet_temperature_warn_c",
                                  "fet_temperature_stop_c", "motor_temperature_warn_c", "motor_temperature_stop_c",
                                  "torque_shortfall_warn_nm", "torque_shortfall_stop_nm"))
    if s.bus_voltage_warn_v and s.bus_voltage_stop_v and s.bus_voltage_warn_v < s.bus_voltage_stop_v:
        raise ConfigError("[safety] bus_voltage_warn_v must be at or above bus_voltage_stop_v (the warning "
                          "comes first as the voltage falls)")
    for name in ("fet_temperature", "motor_temperature", "torque_shortfall"):
        warn, stop = getattr(s, f"{name}_warn_c" if "temp" in name else f"{name}_warn_nm"), \
            getattr(s, f"{name}_stop_c" if "temp" in name else f"{name}_stop_nm")
        if warn and stop and warn > stop:
            unit = "c" if "temp" in name else "nm"
            raise ConfigError(f"[safety] {name}_warn_{unit} must be at or below {name}_stop_{unit}")
    if not s.torque_shortfall_samples >= 1:
        raise ConfigError(f"[safety] torque_shortfall_samples must be >= 1, got {s.torque_shortfall_samples}")


def check_firmware_sim(config: Config) -> None:
    f = config.firmware_sim
    _non_negative("[firmware_sim]", f, ("watchdog_timeout_s", "velocity_noise_rev_s", "encoder_cpr"))
    _positive("[firmware_sim]", f, ("torque_limit_nm", "plant_step_s", "lockstep_step_s"))
    if not 0 <= f.spin_s < 0.001:
        raise ConfigError(f"[firmware_sim] spin_s must be >= 0 and below its 1 ms tick, got {f.spin_s}")
    if not 0 <= f.sched_fifo_priority <= 99:
        raise ConfigError(f"[firmware_sim] sched_fifo_priority must be 0 (off) or 1..99, got {f.sched_fifo_priority}")
    if abs(f.clock_drift_ppm) > 10_000:
        raise ConfigError(f"[firmware_sim] clock_drift_ppm must be within +-10000, got {f.clock_drift_ppm}")
    if f.phase_s is not None and not 0 <= f.phase_s < 0.001:
        raise ConfigError(f"[firmware_sim] phase_s must be in [0, 0.001) s, got {f.phase_s}")
    encoder = config.boards.encoder_period_s
    if encoder and f.plant_step_s > encoder + 1e-12:
        raise ConfigError("[firmware_sim] plant_step_s must not exceed [boards] encoder_period_s")
    if f.wheel_nodes and sorted(f.wheel_nodes) != sorted(config.can.node_ids):
        raise ConfigError(f"[firmware_sim] wheel_nodes {f.wheel_nodes} must be the boards of [can] node_ids "
                          f"{list(config.can.node_ids)} in some order")
    _directions("[firmware_sim] motor_directions", f.motor_directions)
    for key in ("firmware_version", "hardware_version"):
        try:
            parse_version(getattr(f, key))
        except ConfigError as exc:
            raise ConfigError(f"[firmware_sim] {key}: {exc}") from None
    p = f.power
    _positive("[firmware_sim.power]", p, ("supply_voltage_v", "torque_constant_nm_per_a",
                                          "motor_thermal_time_constant_s", "fet_thermal_time_constant_s"))
    _non_negative("[firmware_sim.power]", p, ("source_resistance_ohm", "phase_resistance_ohm", "fet_resistance_ohm",
                                              "motor_thermal_resistance_c_per_w", "fet_thermal_resistance_c_per_w",
                                              "undervoltage_trip_v"))


def check_daemon(config: Config) -> None:
    d = config.daemon
    if not 1.0 <= d.rate_hz <= 10_000.0:
        raise ConfigError(f"[daemon] rate_hz must be in 1..10000, got {d.rate_hz}")
    _positive("[daemon]", d, ("max_encoder_age_s", "heartbeat_timeout_s", "startup_timeout_s", "arming_timeout_s",
                              "lockstep_timeout_s", "torque_limit_nm", "status_interval_s", "max_wheel_speed_rad_s",
                              "max_inconsistent_per_s"))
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
    _one_of("[daemon] on_start", d.on_start, ON_START)
    _positive_per_axis("[daemon] stop_deceleration", d.stop_deceleration)
    _positive_per_axis("[daemon] stop_jerk", d.stop_jerk)
    _positive_per_axis("[daemon] rest_velocity", d.rest_velocity)
    _positive("[daemon]", d, ("stop_timeout_s", "max_send_failure_s"))
    _non_negative("[daemon]", d, ("send_retries", "safe_stop_retry_s"))
    _one_of("[daemon] on_fault", d.on_fault, ON_FAULT)
    _one_of("[daemon] tick", d.tick, TICKS)
    if not 0 <= d.phase_guard_s < 0.5 / d.rate_hz:
        raise ConfigError(f"[daemon] phase_guard_s must be >= 0 and below half a period, got {d.phase_guard_s}")
    if not 0 <= d.phase_wait_s < 0.5 / d.rate_hz:
        raise ConfigError(f"[daemon] phase_wait_s must be >= 0 and below half a period, got {d.phase_wait_s}")
    if d.send_retries > 10:
        raise ConfigError(f"[daemon] send_retries must be at most 10 (a tick has to end), got {d.send_retries}")


def check_commands(config: Config) -> None:
    c = config.commands
    _positive("[commands]", c, ("timeout_s", "max_rate_hz", "status_rate_hz"))
    _positive_per_axis("[commands] max_acceleration", c.max_acceleration)
    _positive_per_axis("[commands] max_jerk", c.max_jerk)


def check_logging(config: Config) -> None:
    lg = config.logging
    _one_of("[logging] on_failure", lg.on_failure, ON_LOG_FAILURE)
    _one_of("[logging] encoding", lg.encoding, LOG_ENCODINGS)
    if not lg.chunk_interval_s > 0 or lg.rotate_bytes < 0 or lg.rotate_s < 0:
        raise ConfigError("[logging] chunk_interval_s must be > 0; rotate_bytes and rotate_s >= 0")
    if lg.keep_bytes < 0 or not lg.keep_days >= 0:
        raise ConfigError("[logging] keep_bytes and keep_days must be >= 0 (0: keep every file)")


def check_live(config: Config) -> None:
    v = config.live
    if not 1 <= v.port <= 65535:
        raise ConfigError(f"[live] port must be in 1..65535, got {v.port}")
    if not v.host:
        raise ConfigError("[live] host must not be empty (127.0.0.1: this machine only)")
    if not 0 < v.rate_hz <= 1000:
        raise ConfigError(f"[live] rate_hz must be in (0, 1000], got {v.rate_hz}")
    if bool(v.tls_cert) != bool(v.tls_key):
        raise ConfigError("[live] give both tls_cert and tls_key, or neither")
    if v.client_backlog < 1 or v.path_length < 2:
        raise ConfigError("[live] client_backlog must be >= 1 and path_length >= 2")
    if v.enabled and not config.logging.enabled:
        raise ConfigError("[live] enabled needs [logging] enabled = true: the logger feeds the live server")
    if v.enabled and v.accept_commands and not config.commands.enabled:
        raise ConfigError("[live] accept_commands needs [commands] enabled = true: it is a client of the command "
                          "socket")


def bus_flows(config: Config) -> list[Flow]:
    """What the configuration puts on the bus: torques at the loop's rate, the boards' cyclic messages."""
    axes = len(config.can.node_ids)
    flows = [Flow("torque commands", axes * config.daemon.rate_hz, config.can.torque_frame_bytes)]
    boards = config.boards
    if boards.encoder_period_s:
        flows.append(Flow("encoder estimates", axes / boards.encoder_period_s, 8))
    if boards.heartbeat_period_s:
        flows.append(Flow("heartbeats", axes / boards.heartbeat_period_s, 8))
    if boards.telemetry_rate_hz:
        per_s = axes * TELEMETRY_MESSAGES * boards.telemetry_rate_hz
        if boards.telemetry == "poll":
            flows.append(Flow("telemetry requests (RTR)", per_s, 0))
        flows.append(Flow("telemetry", per_s, 8))
    return flows


def budget_of(config: Config) -> Budget:
    return bus_budget(config.can.bitrate, config.daemon.rate_hz, bus_flows(config))


def check_budget(config: Config) -> None:
    budget = budget_of(config)
    if budget.load > MAX_LOAD:
        raise ConfigError(f"[can] the bus cannot carry this: {budget.describe()}; lower [daemon] rate_hz, "
                          "raise [can] bitrate, or send 4-byte torque frames")


CHECKS = (check_robot, check_controller, check_trajectory, check_simulation, check_can, check_boards,
          check_safety, check_firmware_sim, check_daemon, check_commands, check_logging, check_live, check_budget)


def validate(config: Config) -> None:
    """Every rule, section by section; raises ConfigError with one line on the first problem."""
    for check in CHECKS:
        check(config)
