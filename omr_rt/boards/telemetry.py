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
# each telemetry message's two fields, named as BoardTelemetry's (once, not per frame: read() takes them)
_FIELDS = {cls: tuple(f.name for f in fields(cls)) for cls in cs.TELEMETRY}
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
        names = _FIELDS.get(kind)
        if names is None:
            return  # host -> board commands seen on the bus
        a, b = (getattr(message, name) for name in names)
        bounds = PLAUSIBLE.get(kind)
        if bounds is not None:
            (lo0, hi0), (lo1, hi1) = bounds
            if not (lo0 <= a <= hi0 and lo1 <= b <= hi1):  # NaN fails too
                board.implausible += 1
                return
        setattr(board, names[0], a)  # the report's fields carry BoardTelemetry's names
        setattr(board, names[1], b)
        board.received += 1
        board.samples[kind] = board.samples.get(kind, 0) + 1

    def __getitem__(self, node: int) -> BoardTelemetry:
        return self.boards[node]

    def __iter__(self):
        return iter(self.boards[n] for n in self.node_ids)
