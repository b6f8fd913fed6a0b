"""The ODrive settings this daemon needs, read and judged by the pre-flight, written by setup-boards.

One table (:func:`wanted_settings`) says what each endpoint should hold for a
config: the cyclic messages' rates ([boards] periods, and the telemetry ones
when [boards] telemetry is "cyclic", else 0: polled), the watchdog on at
[boards] watchdog_timeout_s, the torque-mode velocity limiter off (it clamps
the torque to (vel_limit - vel) vel_gain and fights tau_BV). Others are only
read and judged (:func:`judge_settings`): the current limit times the torque
constant against [daemon] torque_limit_nm. Paths are ODrive 0.6's. Pure.
"""

from __future__ import annotations

from .judge import Line

WATCHDOG, WATCHDOG_TIMEOUT = "axis0.config.enable_watchdog", "axis0.config.watchdog_timeout"
LIMITER = "axis0.controller.config.enable_torque_mode_vel_limit"
VEL_LIMIT, VEL_GAIN = "axis0.controller.config.vel_limit", "axis0.controller.config.vel_gain"
TORQUE_CONSTANT, CURRENT_LIMIT = "axis0.config.motor.torque_constant", "axis0.config.motor.current_soft_max"
ENCODER_RATE, HEARTBEAT_RATE = "axis0.config.can.encoder_msg_rate_ms", "axis0.config.can.heartbeat_msg_rate_ms"
TELEMETRY_RATES = tuple(f"axis0.config.can.{name}_msg_rate_ms"
                        for name in ("error", "iq", "temperature", "bus_voltage", "torques", "powers"))
READ_ONLY = (VEL_LIMIT, VEL_GAIN, TORQUE_CONSTANT, CURRENT_LIMIT)


def _ms(period_s: float) -> int:
    return int(round(period_s * 1000)) if period_s else 0


def wanted_settings(config) -> dict:
    """Endpoint path -> the value this config needs on every board."""
    b = config.boards
    telemetry_ms = _ms(1.0 / b.telemetry_rate_hz) if b.telemetry == "cyclic" and b.telemetry_rate_hz else 0
    wanted = {ENCODER_RATE: _ms(b.encoder_period_s), HEARTBEAT_RATE: _ms(b.heartbeat_period_s),
              WATCHDOG: True, WATCHDOG_TIMEOUT: b.watchdog_timeout_s, LIMITER: False}
    wanted.update({path: telemetry_ms for path in TELEMETRY_RATES})
    return wanted


def paths_to_read() -> tuple[str, ...]:
    from ..config import from_dict  # the paths do not depend on the config's values

    return tuple(wanted_settings(from_dict({}))) + READ_ONLY


def judge_settings(node: int, values: dict, config) -> list[Line]:
    """``values``: path -> value read (a missing path was not answered or not in the file)."""
    wanted, lines = wanted_settings(config), []
    fix = "(omr-rt setup-boards writes it)"

    def missing(path):
        lines.append(Line(node, path, "not read", "warn", "no answer to its RxSdo read, or not in the endpoints file"))

    if WATCHDOG in values:
        if not values[WATCHDOG]:
            lines.append(Line(node, "watchdog", "off", "refuse",
                              f"a board that loses the host keeps its last torque: set {WATCHDOG} = True and "
                              f"{WATCHDOG_TIMEOUT} = {wanted[WATCHDOG_TIMEOUT]:g} {fix}"))
        elif WATCHDOG_TIMEOUT in values:
            timeout, want = values[WATCHDOG_TIMEOUT], wanted[WATCHDOG_TIMEOUT]
            verdict = "refuse" if timeout <= 0 else "ok" if want / 2 <= timeout <= want * 2 else "warn"
            lines.append(Line(node, "watchdog", f"on, timeout {timeout:.3g} s", verdict,
                              "" if verdict == "ok" else f"[boards] watchdog_timeout_s is {want:g} s: set "
                                                         f"{WATCHDOG_TIMEOUT} = {want:g} {fix}"))
    else:
        missing(WATCHDOG)
    if LIMITER in values:
        on = bool(values[LIMITER])
        limit = f", vel_limit {values[VEL_LIMIT]:.3g} rev/s" if VEL_LIMIT in values else ""
        lines.append(Line(node, "torque-mode velocity limiter", ("on" if on else "off") + limit,
                          "refuse" if on else "ok",
                          f"it clamps the torque to (vel_limit - vel) * vel_gain and fights tau_BV: set {LIMITER} = "
                          f"False {fix}" if on else ""))
    else:
        missing(LIMITER)
    for path, what in ((ENCODER_RATE, "encoder estimates"), (HEARTBEAT_RATE, "heartbeats")):
        if path not in values:
            missing(path)
            continue
        value, want = int(values[path]), wanted[path]
        verdict = "ok" if value == want else ("refuse" if value == 0 or value > 1.5 * want else "warn")
        lines.append(Line(node, f"{what} rate", f"{value} ms", verdict,
                          "" if verdict == "ok" else f"set {path} = {want} {fix}"))
    rates = {path: int(values[path]) for path in TELEMETRY_RATES if path in values}
    off = [p for p, v in rates.items() if v != wanted[p]]
    if off:
        mode = config.boards.telemetry
        want = f"them at {wanted[off[0]]} ms" if mode == "cyclic" else "them off (0): the daemon polls"
        lines.append(Line(node, "telemetry rates", ", ".join(f"{p.split('.')[-1]} {rates[p]}" for p in off), "warn",
                          f"[boards] telemetry = \"{mode}\" wants {want} {fix}"))
    if TORQUE_CONSTANT in values and CURRENT_LIMIT in values:
        board_limit = values[TORQUE_CONSTANT] * values[CURRENT_LIMIT]
        needed = config.daemon.torque_limit_nm / config.can.gear_ratio
        text = f"{values[CURRENT_LIMIT]:.3g} A x {values[TORQUE_CONSTANT]:.3g} N m/A = {board_limit:.3g} N m"
        lines.append(Line(node, "torque limit", text, "warn" if board_limit < needed else "ok",
                          f"below [daemon] torque_limit_nm {needed:.3g} N m at the motor: the board clamps what "
                          f"the controller asks above it (raise {CURRENT_LIMIT}, or lower torque_limit_nm)"
                          if board_limit < needed else ""))
    return lines
