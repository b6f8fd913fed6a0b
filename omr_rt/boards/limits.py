"""The [safety] limits on the boards' telemetry: warnings, and the stop that comes before a trip.

:meth:`BoardLimits.check` looks at every board's last report and returns what
crossed a level since the last call, once per crossing: ``("warning", text)``
or ``("stop", text)``. A quantity back inside its warning level may warn again
later. The torque shortfall (the board's torque target minus its estimate,
what a weak or stalled motor does not deliver) counts Get_Torques samples in a
row above a level. Pure bookkeeping.
"""

from __future__ import annotations

import math


class BoardLimits:
    def __init__(self, safety):
        self.s = safety
        self.raised: set = set()  # (node, quantity, level) crossed and not yet back inside
        self.shortfall = {}  # node -> (samples seen, in a row above warn, in a row above stop)

    def _levels(self, board):
        """(quantity, value, warn, stop, below) per limit of one board; ``below``: the limit is a minimum."""
        s = self.s
        return (("bus voltage", board.bus_voltage_v, s.bus_voltage_warn_v, s.bus_voltage_stop_v, True, "V",
                 "bus_voltage"),
                ("FET temperature", board.fet_temperature_c, s.fet_temperature_warn_c, s.fet_temperature_stop_c,
                 False, "deg C", "fet_temperature"),
                ("motor temperature", board.motor_temperature_c, s.motor_temperature_warn_c,
                 s.motor_temperature_stop_c, False, "deg C", "motor_temperature"))

    def check(self, reports) -> list[tuple[str, str]]:
        out = []
        for board in reports:
            for quantity, value, warn, stop, below, unit, key in self._levels(board):
                if not math.isfinite(value):
                    continue
                for level, limit in (("warning", warn), ("stop", stop)):  # a warning first, also when both at once
                    if not limit:
                        continue
                    crossed = value < limit if below else value > limit
                    tag = (board.node_id, quantity, level)
                    if crossed and tag not in self.raised:
                        self.raised.add(tag)
                        suffix = "stop" if level == "stop" else "warn"
                        out.append((level, f"node {board.node_id}: {quantity} {value:.2f} {unit} "
                                           f"{'below' if below else 'above'} {limit:g} {unit} "
                                           f"([safety] {key}_{suffix}_{'v' if unit == 'V' else 'c'})"))
                    elif not crossed:
                        self.raised.discard(tag)
            out += self._shortfall(board)
        return out

    def _shortfall(self, board) -> list[tuple[str, str]]:
        s = self.s
        seen, above_warn, above_stop = self.shortfall.get(board.node_id, (0, 0, 0))
        if board.torque_samples == seen or not math.isfinite(board.torque_target_nm):
            return []
        missing = abs(board.torque_target_nm - board.torque_estimate_nm)
        above_warn = above_warn + 1 if s.torque_shortfall_warn_nm and missing > s.torque_shortfall_warn_nm else 0
        above_stop = above_stop + 1 if s.torque_shortfall_stop_nm and missing > s.torque_shortfall_stop_nm else 0
        self.shortfall[board.node_id] = (board.torque_samples, above_warn, above_stop)
        out = []
        for level, count, limit, suffix in (("warning", above_warn, s.torque_shortfall_warn_nm, "warn"),
                                            ("stop", above_stop, s.torque_shortfall_stop_nm, "stop")):
            tag = (board.node_id, "torque shortfall", level)
            if count >= s.torque_shortfall_samples and tag not in self.raised:
                self.raised.add(tag)
                out.append((level, f"node {board.node_id}: the motor delivers {board.torque_estimate_nm:.2f} of "
                                   f"{board.torque_target_nm:.2f} N m, {missing:.2f} N m short for "
                                   f"{count} samples ([safety] torque_shortfall_{suffix}_nm {limit:g})"))
            elif count == 0:
                self.raised.discard(tag)
        return out
