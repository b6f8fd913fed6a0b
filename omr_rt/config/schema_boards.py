"""The configuration's sections about the motor boards: what they send, the limits on what they
report, and the simulated boards' electrics (:mod:`omr_rt.config.schema` re-exports them)."""

from __future__ import annotations

from dataclasses import dataclass

TELEMETRY_MODES = ("poll", "cyclic")  # [boards] telemetry: asked for by RTR, or sent by the boards
PREFLIGHT = ("refuse", "warn")  # [boards] preflight: what a failed pre-flight check does before arming


@dataclass(frozen=True)
class BoardsConfig:
    """What the motor boards send, as configured on them (ODrive: ``<axis>.config.can``).

    The daemon expects these (its loss monitor and the bus budget), and
    ``firmware-sim`` sends at them. Periods in s; 0: the board does not send it.
    """

    encoder_period_s: float = 0.001  # ODrive encoder_msg_rate_ms = 1 (its default 10 is too slow)
    heartbeat_period_s: float = 0.1  # ODrive heartbeat_msg_rate_ms = 100
    watchdog_timeout_s: float = 0.1  # <axis>.config.watchdog_timeout, with enable_watchdog on
    # bus voltage and current, temperatures, Iq, torques, powers and errors, each message at this rate
    # per board [Hz] (0: none); TELEMETRY_MODES: "poll" asks for them by RTR, "cyclic" expects the boards
    # to send them (<axis>.config.can.<name>_msg_rate_ms, as setup-boards writes them)
    telemetry_rate_hz: float = 10.0
    telemetry: str = "poll"
    # PREFLIGHT: before arming, a failed check of the boards refuses to arm (exit 2), or is a warning
    preflight: str = "refuse"
    preflight_window_s: float = 0.25  # the daemon measures the boards' message periods this long
    # ODrive's flat_endpoints.json for the boards' firmware (relative to the config file's folder):
    # with it the pre-flight reads the watchdog, limiter and limits by RxSdo, and setup-boards writes them
    endpoints_json: str = ""


@dataclass(frozen=True)
class SafetyConfig:
    """Limits on what the boards report (their telemetry), 0 for none: crossing a warning level is an
    event and a systemd STATUS line, crossing a stop level is a controlled stop (to rest, then zero
    torque and IDLE), meant to come before the board disarms itself at its own limits.

    Bus voltage [V] (stop when below), FET and motor temperatures [deg C] (stop when above), and the
    torque a motor does not deliver, the board's torque target minus its estimate [N m at the motor],
    for ``torque_shortfall_samples`` telemetry samples in a row."""

    bus_voltage_warn_v: float = 20.0
    bus_voltage_stop_v: float = 18.0
    fet_temperature_warn_c: float = 80.0
    fet_temperature_stop_c: float = 95.0
    motor_temperature_warn_c: float = 80.0
    motor_temperature_stop_c: float = 100.0
    torque_shortfall_warn_nm: float = 0.5
    torque_shortfall_stop_nm: float = 1.0
    torque_shortfall_samples: int = 3


@dataclass(frozen=True)
class PowerConfig:
    """The simulated boards' supply, motors and thermal model (``[firmware_sim.power]``).

    Iq = torque / torque constant; the bus current of a board is its electrical power over the
    bus voltage; the bus voltage is the supply's less the source resistance times the boards'
    total current. Motor and FET (inverter) temperatures follow first-order models heated by
    Iq^2 R. The boards disarm at the trip levels (as ODrive at its own limits)."""

    supply_voltage_v: float = 24.0
    source_resistance_ohm: float = 0.05
    torque_constant_nm_per_a: float = 0.8  # ODrive: 8.27 / KV [rpm/V]; a direct-drive hub motor
    phase_resistance_ohm: float = 0.1
    fet_resistance_ohm: float = 0.02
    ambient_c: float = 25.0
    motor_thermal_resistance_c_per_w: float = 2.0
    motor_thermal_time_constant_s: float = 60.0
    fet_thermal_resistance_c_per_w: float = 5.0
    fet_thermal_time_constant_s: float = 20.0
    undervoltage_trip_v: float = 12.0  # config.dc_bus_undervoltage_trip_level
    motor_temperature_trip_c: float = 120.0
    fet_temperature_trip_c: float = 120.0
