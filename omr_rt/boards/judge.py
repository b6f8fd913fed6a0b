"""The pre-flight's verdicts: what was measured and read of each board, judged against the config.

Pure: numbers in, :class:`Line` out. :mod:`omr_rt.boards.preflight` collects
the measurements; ``omr-rt check-boards`` prints the lines as a table and the
daemon logs them before arming. A line is ``ok``, ``info`` (evidence, such as
the last disarm reason), ``warn`` or ``refuse``; each ``refuse`` says which
ODrive setting (or what else) to change.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..canbus.budget import WARN_LOAD
from ..canbus.odrive_enums import error_names
from .limits import levels, past

MIN_FIRMWARE = (0, 6, 0)
PROTOCOL_VERSION = 2  # CANSimple of firmware 0.6.x reports 2 in Get_Version
VERDICTS = ("ok", "info", "warn", "refuse")


@dataclass(frozen=True)
class Line:
    node: int | None  # None: the bus, not one board
    check: str
    value: str
    verdict: str  # VERDICTS
    detail: str = ""

    def text(self) -> str:
        where = "bus" if self.node is None else f"node {self.node}"
        return f"{where}: {self.check}: {self.value}" + (f" -- {self.detail}" if self.detail else "")

    def as_dict(self) -> dict:
        return asdict(self)


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms"


def presence(node: int, versions: int, asked: int, heartbeats: int) -> list[Line]:
    if not versions and not heartbeats:
        return [Line(node, "present", "no answer", "refuse",
                     "no heartbeat and no answer to Get_Version: is the board on the bus with this node id "
                     "(<axis>.config.can.node_id), at [can] bitrate, and the bus terminated (120 ohm at both ends)?")]
    if versions > max(1, asked):
        return [Line(node, "present", f"{versions} answers to {asked} Get_Version request(s)", "refuse",
                     "two boards answer this node id: give each board its own <axis>.config.can.node_id")]
    return [Line(node, "present", "answers", "ok")]


def firmware(node: int, version) -> list[Line]:
    """``version``: the board's Get_Version answer, or None."""
    if version is None:
        return [Line(node, "firmware", "no answer to Get_Version", "refuse",
                     "firmware before 0.6 does not answer Get_Version: update the board to ODrive firmware 0.6")]
    lines = []
    fw = version.firmware
    text = f"{version.fw_version}{' (unreleased)' if version.fw_unreleased else ''}, hardware {version.hw_version}"
    if version.protocol_version != PROTOCOL_VERSION:
        lines.append(Line(node, "protocol", f"CANSimple protocol version {version.protocol_version}", "refuse",
                          f"unknown protocol version (firmware 0.6 reports {PROTOCOL_VERSION}): omr-rt speaks "
                          "CANSimple of ODrive firmware 0.6"))
    if fw < MIN_FIRMWARE:
        lines.append(Line(node, "firmware", text, "refuse",
                          "omr-rt needs ODrive firmware 0.6 or newer: update it (odrivetool, or the ODrive GUI)"))
    else:
        lines.append(Line(node, "firmware", text, "ok"))
    return lines


def errors(node: int, active: int, disarm_reason: int) -> list[Line]:
    if active < 0:
        return [Line(node, "errors", "no answer to Get_Error", "warn", "the last fault is not known")]
    value = f"active {error_names(active)}, disarm reason {error_names(disarm_reason)}"
    if active:
        return [Line(node, "errors", value, "warn", "arming clears them (Clear_Errors); a fault that persists "
                                                    "comes back")]
    return [Line(node, "errors", value, "info" if disarm_reason else "ok")]


def encoder_period(node: int, measured_s: float | None, expected_s: float, max_age_s: float,
                   max_loss: float = 0.5) -> list[Line]:
    """``measured_s``: the period measured, inf when none came, None when not measured (lockstep).
    Refused where the loss monitor would count ``max_loss`` ([daemon] max_encoder_loss) of the estimates
    as lost; a warning from half that (a loaded host's board simulator skips ticks too)."""
    setting = f"<axis>.config.can.encoder_msg_rate_ms = {max(1, round(expected_s * 1e3))}"
    if measured_s is None:
        return [Line(node, "encoder period", "not measured (lockstep)", "info")]
    if math.isinf(measured_s):
        return [Line(node, "encoder period", "no estimates", "refuse",
                     f"the board sends no cyclic encoder estimates: set {setting}")]
    value = f"{_ms(measured_s)} (expected {_ms(expected_s)})"
    if measured_s > max_age_s:
        return [Line(node, "encoder period", value, "refuse",
                     f"longer than [daemon] max_encoder_age_s {_ms(max_age_s)}: every tick would FAULT; set {setting}")]
    if measured_s < 0.5 * expected_s:
        return [Line(node, "encoder period", value, "warn", f"faster than [boards] encoder_period_s: the bus "
                                                           f"budget assumes {_ms(expected_s)}")]
    loss = 1.0 - expected_s / measured_s
    if loss >= max_loss:
        return [Line(node, "encoder period", value, "refuse",
                     f"the loss monitor would count {loss:.0%} of the estimates as lost and FAULT (above [daemon] "
                     f"max_encoder_loss {max_loss:.0%}); set {setting} (ODrive's default is 10 ms)")]
    if loss >= max_loss / 2:
        return [Line(node, "encoder period", value, "warn",
                     f"{loss:.0%} fewer estimates than expected: the loss monitor faults at {max_loss:.0%}")]
    return [Line(node, "encoder period", value, "ok")]


def heartbeat_period(node: int, measured_s: float | None, expected_s: float, timeout_s: float) -> list[Line]:
    setting = f"<axis>.config.can.heartbeat_msg_rate_ms = {max(1, round(expected_s * 1e3))}"
    if measured_s is None:
        return [Line(node, "heartbeat period", "not measured", "info")]
    if math.isinf(measured_s):
        return [Line(node, "heartbeat period", "no heartbeats", "refuse",
                     f"the board sends no cyclic heartbeats: set {setting}")]
    value = f"{_ms(measured_s)} (expected {_ms(expected_s)})"
    if measured_s >= timeout_s:
        return [Line(node, "heartbeat period", value, "refuse",
                     f"at or above [daemon] heartbeat_timeout_s {_ms(timeout_s)}: set {setting}")]
    if measured_s > 1.5 * expected_s:
        return [Line(node, "heartbeat period", value, "warn", f"slower than [boards] heartbeat_period_s: {setting}")]
    return [Line(node, "heartbeat period", value, "ok")]


def telemetry(node: int, board, safety) -> list[Line]:
    """Bus voltage and temperatures now against the [safety] levels: a stop level refuses to arm."""
    lines = []
    # not the torque shortfall (the last): no torque is commanded before arming
    for check, _, value, warn, stop, below, unit, _, _ in levels(board, safety)[:-1]:
        if not math.isfinite(value):
            lines.append(Line(node, check, "not reported", "warn", "no answer to its Get_* request"))
            continue
        text = f"{value:.1f} {unit}"
        if past(value, stop, below):
            lines.append(Line(node, check, text, "refuse", f"past the [safety] stop level {stop:g} {unit}"))
        elif past(value, warn, below):
            lines.append(Line(node, check, text, "warn", f"past the [safety] warning level {warn:g} {unit}"))
        else:
            lines.append(Line(node, check, text, "ok"))
    return lines


def bus_load(load: float | None, window_s: float, bitrate: int) -> list[Line]:
    if load is None:
        return [Line(None, "bus load", "not measured (lockstep)", "info")]
    value = f"{load:.1%} of {bitrate / 1e6:g} Mbit/s over {window_s:g} s"
    if load > 1.0:
        return [Line(None, "bus load", value, "refuse", "more than the bus carries: frames are being lost")]
    if load > WARN_LOAD:
        return [Line(None, "bus load", value, "warn", f"above {WARN_LOAD:.0%}")]
    return [Line(None, "bus load", value, "ok")]


def foreign_nodes(nodes) -> list[Line]:
    return [Line(n, "not configured", "sends heartbeats", "warn", "a board on the bus that is not in [can] node_ids: "
                                                                "a wrong node id, or a swapped one?")
            for n in sorted(nodes)]
