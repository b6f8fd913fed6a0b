"""The robot the boards drive: eq. (1) integrated with the applied torques.

Wheel angles are integrated alongside the pose from thetadot = B(phi)^T qdot.
The model's wheel friction ([plant] over [robot]: viscous and Coulomb, per
wheel; see :mod:`omr_rt.control.friction`) takes its part of the motor torque. Encoder
realism (all off by default): counts-per-revolution quantisation of the
position, Gaussian noise on the velocity estimate. Random numbers come from one
seeded generator, so runs repeat.
"""

from __future__ import annotations

import math
import random

from omr_rt.canbus.cansimple import WheelUnits
from omr_rt.config import FirmwareSimConfig
from omr_rt.control.integration import euler_step
from omr_rt.control.model import RobotModel


class Plant:
    def __init__(self, model: RobotModel, units: WheelUnits, cfg: FirmwareSimConfig,
                 initial_pose=(0.0, 0.0, 0.0), initial_velocity=(0.0, 0.0, 0.0)):
        self.model, self.units, self.cfg = model, units, cfg
        self.q = tuple(initial_pose)
        self.qdot = tuple(initial_velocity)
        self.wheel_angles = [0.0, 0.0, 0.0]  # rad at the wheel
        self.time_s = 0.0
        self._rng = random.Random(cfg.seed)

    def wheel_speeds(self):
        return self.model.wheel_speeds(self.q[2], self.qdot)

    def advance(self, motor_torques, duration_s: float) -> None:
        """Integrate for duration_s in steps of at most plant_step_s (explicit Euler)."""
        steps = max(1, int(math.ceil(duration_s / self.cfg.plant_step_s - 1e-9)))
        dt = duration_s / steps
        wheel_torque, model = self.units.wheel_torque, self.model
        tau = tuple(wheel_torque(t) for t in motor_torques)
        for _ in range(steps):
            speeds = self.wheel_speeds()
            self.q, self.qdot = euler_step(model, self.q, self.qdot, tau, dt)
            for i in range(3):
                self.wheel_angles[i] += dt * speeds[i]
        self.time_s += duration_s

    def encoder_estimate(self, wheel: int) -> tuple[float, float]:
        """(pos [rev], vel [rev/s]) at the motor of ``wheel`` (0, 1, 2), as the board reports it."""
        pos = self.units.motor_turns(self.wheel_angles[wheel])
        vel = self.units.motor_turns(self.wheel_speeds()[wheel])
        cpr = self.cfg.encoder_cpr
        if cpr:
            pos = math.floor(pos * cpr) / cpr
        if self.cfg.velocity_noise_rev_s:
            vel += self._rng.gauss(0.0, self.cfg.velocity_noise_rev_s)
        return pos, vel
