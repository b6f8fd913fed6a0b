"""The [safety] limits on the boards' telemetry: warnings, and the stop that comes before a trip.

:meth:`BoardLimits.check` looks at every board's last report and returns what
crossed a level since the last call, once per crossing: ``("warning", text)``
or ``("stop", text)``, a warning first when both are crossed at once. A level
counts as crossed after samples in a row beyond it (new frames of the
message): :data:`SAMPLES_IN_A_ROW` for the bus voltage and the temperatures
(one corrupt frame is not a low battery), ``torque_shortfall_samples`` for
the torque shortfall, the board's torque target minus its estimate (what a
weak or stalled motor does not deliver). A quantity back inside its level may
cross it again later. Pure bookkeeping.
"""

from __future__ import annotations

from typing import NamedTuple

from ..canbus import cansimple as cs

SAMPLES_IN_A_ROW = 2


class Level(NamedTuple):
    """A telemetry quantity of a board against its [safety] levels (0: a level not set)."""

    quantity: str
    message: type  # the CANSimple message that reports it
    value: float
    warn: float
    stop: float
    below: bool  # a lower limit (the bus voltage), else an upper one
    unit: str
    key: str  # the [safety] key, with {} for warn or stop
    needed: int  # samples in a row past a level before it counts as crossed


def levels(board, safety) -> tuple[Level, ...]:
    """Every limited quantity of ``board`` (its last report) now. The torque shortfall comes last:
    it means something only while torques are commanded, so the pre-flight leaves it out."""
    s = safety
    shortfall = abs(board.torque_target_nm - board.torque_estimate_nm)
    return (Level("bus voltage", cs.BusVoltageCurrent, board.bus_voltage_v, s.bus_voltage_warn_v, s.bus_voltage_stop_v,
                  True, "V", "bus_voltage_{}_v", SAMPLES_IN_A_ROW),
            Level("FET temperature", cs.GetTemperature, board.fet_temperature_c, s.fet_temperature_warn_c,
                  s.fet_temperature_stop_c, False, "deg C", "fet_temperature_{}_c", SAMPLES_IN_A_ROW),
            Level("motor temperature", cs.GetTemperature, board.motor_temperature_c, s.motor_temperature_warn_c,
                  s.motor_temperature_stop_c, False, "deg C", "motor_temperature_{}_c", SAMPLES_IN_A_ROW),
            Level("torque shortfall", cs.GetTorques, shortfall, s.torque_shortfall_warn_nm, s.torque_shortfall_stop_nm,
                  False, "N m", "torque_shortfall_{}_nm", s.torque_shortfall_samples))


def past(value: float, limit: float, below: bool) -> bool:
    """Beyond ``limit`` (0: no limit): under it for a lower limit, over it for an upper one."""
    return bool(limit) and (value < limit if below else value > limit)


class BoardLimits:
    def __init__(self, safety):
        self.s = safety
        self.raised: set = set()  # (node, quantity, level) crossed and not yet back inside
        self.rows: dict = {}  # (node, quantity) -> (samples seen, in a row past warn, in a row past stop)

    def check(self, reports) -> list[tuple[str, str]]:
        out = []
        for board in reports:
            for quantity, kind, value, warn, stop, below, unit, key, needed in levels(board, self.s):
                samples = board.samples.get(kind, 0)
                seen, past_warn, past_stop = self.rows.get((board.node_id, quantity), (0, 0, 0))
                if samples == seen:
                    continue
                past_warn = past_warn + 1 if past(value, warn, below) else 0
                past_stop = past_stop + 1 if past(value, stop, below) else 0
                self.rows[(board.node_id, quantity)] = (samples, past_warn, past_stop)
                for level, count, limit, suffix in (("warning", past_warn, warn, "warn"), ("stop", past_stop, stop, "stop")):
                    tag = (board.node_id, quantity, level)
                    if count >= needed and tag not in self.raised:
                        self.raised.add(tag)
                        out.append((level, self._text(board, quantity, value, limit, below, unit, key.format(suffix),
                                                      count)))
                    elif count == 0:
                        self.raised.discard(tag)
        return out

    @staticmethod
    def _text(board, quantity, value, limit, below, unit, key, count) -> str:
        if quantity == "torque shortfall":
            return (f"node {board.node_id}: the motor delivers {board.torque_estimate_nm:.2f} of "
                    f"{board.torque_target_nm:.2f} N m, {value:.2f} N m short for {count} samples "
                    f"([safety] {key} {limit:g})")
        return (f"node {board.node_id}: {quantity} {value:.2f} {unit} {'below' if below else 'above'} {limit:g} {unit} "
                f"([safety] {key})")
