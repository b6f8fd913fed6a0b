"""The boards' reports as the host last received them: telemetry, versions, endpoint values.

The hardware component (:mod:`omr_rt.daemon.hardware`) hands every decoded
frame that is not a heartbeat or an encoder estimate to
:meth:`BoardReports.take`; everything else only reads. Times are the
hardware's clock [s]; values in the boards' units (V, A, deg C, N m at the
motor, W). A value no board can report (not finite, or outside
:data:`PLAUSIBLE`: a corrupt frame, a babbling node) is counted in
``implausible`` and not kept. Real-time safe: a few attribute stores per frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from ..canbus import cansimple as cs

NAN = math.nan
# what an ODrive board can report at all, per message (its two values): beyond is a corrupt frame
PLAUSIBLE = {cs.BusVoltageCurrent: ((0.0, 100.0), (-500.0, 500.0)), cs.GetTemperature: ((-60.0, 250.0), (-60.0, 250.0)),
             cs.GetIq: ((-1000.0, 1000.0), (-1000.0, 1000.0)), cs.GetTorques: ((-1000.0, 1000.0), (-1000.0, 1000.0)),
             cs.GetPowers: ((-1e5, 1e5), (-1e5, 1e5))}


@dataclass
class BoardTelemetry:
    """One board's last telemetry; NaN (or -1 for the error words) until received."""

    node_id: int
    bus_voltage_v: float = NAN
    bus_current_a: float = NAN
    fet_temperature_c: float = NAN
    motor_temperature_c: float = NAN
    iq_setpoint_a: float = NAN
    iq_measured_a: float = NAN
    torque_target_nm: float = NAN
    torque_estimate_nm: float = NAN
    electrical_power_w: float = NAN
    mechanical_power_w: float = NAN
    active_errors: int = -1
    disarm_reason: int = -1
    received: int = 0  # telemetry frames taken
    implausible: int = 0  # telemetry frames not taken: values no board reports
    samples: dict = field(default_factory=dict)  # message class -> frames of it taken (the limits count samples)
    updated: float = -math.inf  # time of the last one
    # answers to requests: Get_Version (all of them: two answers to one request are two boards)
    versions: list = field(default_factory=list)
    sdo: dict = field(default_factory=dict)  # endpoint id -> (value bytes, time)

    def values(self) -> dict:
        """The telemetry fields by name (for the log and the check tables)."""
        return {name: getattr(self, name) for name in TELEMETRY_FIELDS}


TELEMETRY_FIELDS = ("bus_voltage_v", "bus_current_a", "fet_temperature_c", "motor_temperature_c", "iq_setpoint_a",
                    "iq_measured_a", "torque_target_nm", "torque_estimate_nm", "electrical_power_w",
                    "mechanical_power_w", "active_errors", "disarm_reason")


class BoardReports:
    """Per configured node, what it reported; frames of other nodes are not taken."""

    def __init__(self, node_ids):
        self.node_ids = tuple(node_ids)
        self.boards = {n: BoardTelemetry(n) for n in self.node_ids}

    def take(self, node: int, message, now: float) -> None:
        board = self.boards.get(node)
        if board is None:
            return
        kind = type(message)
        if kind is cs.GetVersion:
            board.versions.append((message, now))
            return
        if kind is cs.TxSdo:
            board.sdo[message.endpoint_id] = (message.value, now)
            return
        bounds = PLAUSIBLE.get(kind)
        if bounds is not None:
            (lo0, hi0), (lo1, hi1) = bounds
            a, b = (getattr(message, f.name) for f in fields(message))
            if not (lo0 <= a <= hi0 and lo1 <= b <= hi1):  # NaN fails too
                board.implausible += 1
                return
        if kind is cs.BusVoltageCurrent:
            board.bus_voltage_v, board.bus_current_a = message.bus_voltage_v, message.bus_current_a
        elif kind is cs.GetTemperature:
            board.fet_temperature_c, board.motor_temperature_c = message.fet_temperature_c, message.motor_temperature_c
        elif kind is cs.GetIq:
            board.iq_setpoint_a, board.iq_measured_a = message.iq_setpoint_a, message.iq_measured_a
        elif kind is cs.GetTorques:
            board.torque_target_nm, board.torque_estimate_nm = message.torque_target_nm, message.torque_estimate_nm
        elif kind is cs.GetPowers:
            board.electrical_power_w, board.mechanical_power_w = (message.electrical_power_w,
                                                                  message.mechanical_power_w)
        elif kind is cs.ErrorStatus:
            board.active_errors, board.disarm_reason = message.active_errors, message.disarm_reason
        else:
            return  # host -> board commands seen on the bus
        board.received += 1
        board.samples[kind] = board.samples.get(kind, 0) + 1
        board.updated = now

    def __getitem__(self, node: int) -> BoardTelemetry:
        return self.boards[node]

    def __iter__(self):
        return iter(self.boards[n] for n in self.node_ids)
