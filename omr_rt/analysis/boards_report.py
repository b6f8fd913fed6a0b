"""What a log's /omr/boards channel says of a run: the supply and the motors at their worst.

Per board: the lowest bus voltage [V], the highest bus current [A], the
highest FET and motor temperatures [deg C], and the energy it drew from the
bus [J] (bus voltage x bus current, by the trapezoid rule between records);
and for the run, the lowest voltage, the highest current and temperatures and
the energy of all boards together. Streams: one record at a time. Pure.
"""

from __future__ import annotations

import math


class BoardsReport:
    def __init__(self):
        self.nodes: dict[int, dict] = {}
        self._last: dict[int, tuple[float, float]] = {}  # node -> (t, bus power W)

    def add(self, message: dict) -> None:
        node = message["node"]
        entry = self.nodes.setdefault(node, {"records": 0, "min_bus_voltage_v": None, "peak_bus_current_a": None,
                                             "peak_fet_temperature_c": None, "peak_motor_temperature_c": None,
                                             "energy_j": 0.0})
        entry["records"] += 1
        for key, field, pick in (("min_bus_voltage_v", "bus_voltage_v", min),
                                 ("peak_bus_current_a", "bus_current_a", max),
                                 ("peak_fet_temperature_c", "fet_temperature_c", max),
                                 ("peak_motor_temperature_c", "motor_temperature_c", max)):
            value = message.get(field)
            if value is not None and math.isfinite(value):
                entry[key] = value if entry[key] is None else pick(entry[key], value)
        volts, amps = message.get("bus_voltage_v"), message.get("bus_current_a")
        if volts is None or amps is None:
            return
        power, t = volts * amps, message["t"]
        if node in self._last:
            t0, p0 = self._last[node]
            if t > t0:
                entry["energy_j"] += (t - t0) * (power + p0) / 2
        self._last[node] = (t, power)

    def result(self) -> dict | None:
        """The report's ``boards`` key: None for a log without board telemetry."""
        if not self.nodes:
            return None

        def over(key, pick):
            values = [e[key] for e in self.nodes.values() if e[key] is not None]
            return pick(values) if values else None

        return {"min_bus_voltage_v": over("min_bus_voltage_v", min),
                "peak_bus_current_a": over("peak_bus_current_a", max),
                "peak_fet_temperature_c": over("peak_fet_temperature_c", max),
                "peak_motor_temperature_c": over("peak_motor_temperature_c", max),
                "energy_j": round(sum(e["energy_j"] for e in self.nodes.values()), 6),
                "nodes": {str(n): dict(e, energy_j=round(e["energy_j"], 6)) for n, e in sorted(self.nodes.items())}}


def format_boards(boards: dict | None) -> list[str]:
    if not boards:
        return ["boards: no telemetry in the log"]

    def show(value, unit):
        return "?" if value is None else f"{value:.1f} {unit}"

    return [f"boards: bus voltage min {show(boards['min_bus_voltage_v'], 'V')}, current peak "
            f"{show(boards['peak_bus_current_a'], 'A')}, FET peak {show(boards['peak_fet_temperature_c'], 'deg C')}, "
            f"motor peak {show(boards['peak_motor_temperature_c'], 'deg C')}, energy {boards['energy_j']:.1f} J"]
