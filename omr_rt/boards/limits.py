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

from ..canbus import cansimple as cs

SAMPLES_IN_A_ROW = 2


class BoardLimits:
    def __init__(self, safety):
        self.s = safety
        self.raised: set = set()  # (node, quantity, level) crossed and not yet back inside
        self.rows: dict = {}  # (node, quantity) -> (samples seen, in a row past warn, in a row past stop)

    def _quantities(self, board):
        """(quantity, message, value, warn, stop, below, unit, config key, samples needed in a row)."""
        s = self.s
        shortfall = abs(board.torque_target_nm - board.torque_estimate_nm)
        return (("bus voltage", cs.BusVoltageCurrent, board.bus_voltage_v, s.bus_voltage_warn_v, s.bus_voltage_stop_v,
                 True, "V", "bus_voltage_{}_v", SAMPLES_IN_A_ROW),
                ("FET temperature", cs.GetTemperature, board.fet_temperature_c, s.fet_temperature_warn_c,
                 s.fet_temperature_stop_c, False, "deg C", "fet_temperature_{}_c", SAMPLES_IN_A_ROW),
                ("motor temperature", cs.GetTemperature, board.motor_temperature_c, s.motor_temperature_warn_c,
                 s.motor_temperature_stop_c, False, "deg C", "motor_temperature_{}_c", SAMPLES_IN_A_ROW),
                ("torque shortfall", cs.GetTorques, shortfall, s.torque_shortfall_warn_nm, s.torque_shortfall_stop_nm,
                 False, "N m", "torque_shortfall_{}_nm", s.torque_shortfall_samples))

    def check(self, reports) -> list[tuple[str, str]]:
        out = []
        for board in reports:
            for quantity, kind, value, warn, stop, below, unit, key, needed in self._quantities(board):
                samples = board.samples.get(kind, 0)
                seen, past_warn, past_stop = self.rows.get((board.node_id, quantity), (0, 0, 0))
                if samples == seen:
                    continue
                past_warn = past_warn + 1 if warn and (value < warn if below else value > warn) else 0
                past_stop = past_stop + 1 if stop and (value < stop if below else value > stop) else 0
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
