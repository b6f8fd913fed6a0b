"""What the boards measure, from the plant: torques as delivered, Iq, bus voltage and current,
power, temperatures; and the boards' own limits (a trip disarms the axis).

Per board, each step (:meth:`Electrics.step`):
- the torque the controller asks for: the axis's setpoint, clamped by the
  torque-mode velocity limiter when it is on (ODrive's: into
  [(-vel_limit - v) vel_gain, (vel_limit - v) vel_gain], v the motor's speed
  [rev/s]); that is Torque_Target. A weak motor (the ``torque-limit`` fault)
  delivers less: Torque_Estimate;
- Iq = torque / torque constant; mechanical power = torque x speed; the
  motor's copper loss Iq^2 R_phase and the FETs' Iq^2 R_fet; electrical power =
  mechanical + copper; the board's bus current = (electrical + FET) / Vbus;
- the bus: one supply for all boards behind a source resistance, so
  Vbus = (Vs + sqrt(Vs^2 - 4 R P)) / 2 for the boards' total power P;
- temperatures: first order towards ambient + R_th x loss, with time constant
  tau (the ``overtemp`` fault adds its heating rate to the motor's).

The boards disarm with DC_BUS_UNDER_VOLTAGE, MOTOR_OVER_TEMP or
INVERTER_OVER_TEMP past the trip levels, as ODrive at its own limits. :func:`equip`
sets the boards up as the config says (settings, versions, wiring). Pure,
given the boards, the plant and the fault injector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from omr_rt.canbus import cansimple as cs
from omr_rt.config.schema import PowerConfig

from .settings import initial_settings


@dataclass
class BoardPhysics:
    """One board's measured values (the boards' units: V, A, deg C, N m at the motor, W)."""

    torque_target_nm: float = 0.0
    torque_estimate_nm: float = 0.0
    iq_a: float = 0.0
    bus_current_a: float = 0.0
    electrical_power_w: float = 0.0
    mechanical_power_w: float = 0.0
    motor_temperature_c: float = 25.0
    fet_temperature_c: float = 25.0


class Electrics:
    def __init__(self, power: PowerConfig, node_ids, wheel_of: dict, injector):
        self.power, self.wheel_of, self.injector = power, wheel_of, injector
        self.boards = {n: BoardPhysics(motor_temperature_c=power.ambient_c, fet_temperature_c=power.ambient_c)
                       for n in node_ids}
        self.bus_voltage_v = power.supply_voltage_v
        self.energy_j = 0.0  # drawn from the supply so far
        self._decay = (None, 1.0, 1.0)  # (step, motor, FET): exp(-step / tau) of the first-order models
        # the faults that act here, if any: without, no per-step questions to the injector
        self.faulted = any(f.kind in ("undervoltage", "overtemp", "torque-limit") for f in injector.faults)

    def _decays(self, dt: float) -> tuple[float, float]:
        """exp(-dt / tau) for the motor's and the FETs' thermal models; the step rarely changes."""
        if self._decay[0] != dt:
            p = self.power
            self._decay = (dt, math.exp(-dt / p.motor_thermal_time_constant_s),
                           math.exp(-dt / p.fet_thermal_time_constant_s))
        return self._decay[1], self._decay[2]

    def motor_torques(self, boards, plant, now: float) -> list[float]:
        """The torques the motors deliver now, per wheel (the plant's order) [N m at the motor]."""
        torques = [0.0, 0.0, 0.0]
        for node, axis in boards.axes.items():
            wheel = self.wheel_of[node]
            target = axis.applied_torque()
            s = axis.settings
            if target and s.get("axis0.controller.config.enable_torque_mode_vel_limit"):
                v, limit = plant.motor_speed(wheel), s["axis0.controller.config.vel_limit"]
                gain = s["axis0.controller.config.vel_gain"]
                target = min(max(target, (-limit - v) * gain), (limit - v) * gain)
            weak = self.injector.torque_limit(node, now) if self.faulted else None
            delivered = target if weak is None else max(-weak, min(weak, target))
            physics = self.boards[node]
            physics.torque_target_nm, physics.torque_estimate_nm = target, delivered
            torques[wheel] = delivered
        return torques

    def advance_plant(self, boards, plant, duration_s: float, now: float) -> None:
        """The plant alone for ``duration_s`` with the torques delivered at ``now``: a part of a step
        (until a frame that came in it); :meth:`step` does the rest of the step and the electrics."""
        plant.advance(self.motor_torques(boards, plant, now), duration_s)

    def step(self, boards, plant, duration_s: float, now: float, plant_s: float | None = None) -> None:
        """The plant for ``plant_s`` (default ``duration_s``: where :meth:`advance_plant` took the
        first part of the step, the rest) with the delivered torques, then the electrics of the
        whole ``duration_s`` at ``now``."""
        plant.advance(self.motor_torques(boards, plant, now), duration_s if plant_s is None else plant_s)
        p = self.power
        total = 0.0
        speeds = plant.wheel_speeds()  # rad/s at the wheels: once per step, the motors' from them
        motor_decay, fet_decay = self._decays(duration_s)
        for node, physics in self.boards.items():
            torque, wheel = physics.torque_estimate_nm, self.wheel_of[node]
            physics.iq_a = iq = torque / p.torque_constant_nm_per_a
            physics.mechanical_power_w = torque * plant.units[wheel].motor_turns(speeds[wheel]) * cs.TWO_PI
            copper, fet = iq * iq * p.phase_resistance_ohm, iq * iq * p.fet_resistance_ohm
            physics.electrical_power_w = physics.mechanical_power_w + copper
            total += physics.electrical_power_w + fet
            heating = self.injector.extra_heating(node, now) if self.faulted else 0.0
            target = p.ambient_c + p.motor_thermal_resistance_c_per_w * copper
            physics.motor_temperature_c = target + (physics.motor_temperature_c - target) * motor_decay \
                + heating * duration_s
            target = p.ambient_c + p.fet_thermal_resistance_c_per_w * fet
            physics.fet_temperature_c = target + (physics.fet_temperature_c - target) * fet_decay
        supply = self.injector.supply_voltage(p.supply_voltage_v, now) if self.faulted else p.supply_voltage_v
        discriminant = supply * supply - 4.0 * p.source_resistance_ohm * total
        self.bus_voltage_v = vbus = (supply + math.sqrt(discriminant)) / 2 if discriminant > 0 else supply / 2
        for physics in self.boards.values():
            physics.bus_current_a = ((physics.electrical_power_w + physics.iq_a ** 2 * p.fet_resistance_ohm) / vbus
                                     if vbus > 0 else 0.0)
        self.energy_j += total * duration_s
        self._trip(boards)

    def _trip(self, boards) -> None:
        p = self.power
        for node, axis in boards.axes.items():
            physics, error = self.boards[node], 0
            if self.bus_voltage_v < axis.settings.get("config.dc_bus_undervoltage_trip_level", p.undervoltage_trip_v):
                error |= cs.AxisError.DC_BUS_UNDER_VOLTAGE
            if physics.motor_temperature_c > p.motor_temperature_trip_c:
                error |= cs.AxisError.MOTOR_OVER_TEMP
            if physics.fet_temperature_c > p.fet_temperature_trip_c:
                error |= cs.AxisError.INVERTER_OVER_TEMP
            if error and (axis.armed or not axis.errors & error):
                axis.disarm(error)
                boards.state_changed.add(node)

    def message(self, axis, cmd: int):
        """Message ``cmd`` of ``axis`` as its board would send it now ("encoder": the process's plant)."""
        if cmd == cs.ErrorStatus.CMD:
            return cs.ErrorStatus(axis.errors, axis.disarm_reason)
        if cmd == cs.Heartbeat.CMD:
            return axis.heartbeat()
        if cmd == cs.EncoderEstimates.CMD:
            return "encoder"
        return self.report(axis.node_id, cmd)

    def report(self, node: int, cmd: int):
        """The telemetry message ``cmd`` of ``node`` as its board would send it now."""
        physics = self.boards[node]
        if cmd == cs.GetIq.CMD:
            return cs.GetIq(physics.torque_target_nm / self.power.torque_constant_nm_per_a, physics.iq_a)
        if cmd == cs.GetTemperature.CMD:
            return cs.GetTemperature(physics.fet_temperature_c, physics.motor_temperature_c)
        if cmd == cs.BusVoltageCurrent.CMD:
            return cs.BusVoltageCurrent(self.bus_voltage_v, physics.bus_current_a)
        if cmd == cs.GetTorques.CMD:
            return cs.GetTorques(physics.torque_target_nm, physics.torque_estimate_nm)
        if cmd == cs.GetPowers.CMD:
            return cs.GetPowers(physics.electrical_power_w, physics.mechanical_power_w)
        raise ValueError(f"not a telemetry message: 0x{cmd:02X}")




def equip(config, boards, injector) -> tuple[dict, Electrics]:
    """The simulated boards as the config sets them up: their settings and versions
    (:mod:`firmware_sim.settings`), the misconfigurations among the faults; the wiring
    ([firmware_sim] wheel_nodes: node -> wheel index) and the physics of what they measure."""
    sim = config.firmware_sim
    version = cs.GetVersion(2, *map(int, sim.hardware_version.split(".")), *map(int, sim.firmware_version.split(".")))
    for node, axis in boards.axes.items():
        axis.settings, axis.version = initial_settings(config, node), version
        axis.saved = dict(axis.settings)
    injector.misconfigure(boards)
    boards.settings_version += 1
    wheel_of = {node: wheel for wheel, node in enumerate(sim.wheel_nodes or config.can.node_ids)}
    return wheel_of, Electrics(sim.power, tuple(config.can.node_ids), wheel_of, injector)
