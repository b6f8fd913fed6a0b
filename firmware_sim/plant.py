"""The robot the boards drive: eq. (1) integrated with the applied torques.

Wheel angles are integrated alongside the pose from thetadot = B(phi)^T qdot.
The model's wheel friction ([plant] over [robot]: viscous and Coulomb, per
wheel; see :mod:`omr_rt.control.friction`) takes its part of the motor torque. Encoder
realism (all off by default): counts-per-revolution quantisation of the
position, Gaussian noise on the velocity estimate. Random numbers come from one
seeded generator, so runs repeat.

``units`` are per wheel (:class:`~omr_rt.canbus.cansimple.WheelUnits`, the
gear and the way the motor is mounted: [firmware_sim] motor_directions). With
``wheels_in_air`` the robot is lifted: the body stays, each wheel turns alone
with its inertia J and friction (J thetaddot = tau - tau_f). A person may turn
a wheel by hand (:meth:`Plant.turn_by_hand`, thread-safe): the wheel follows
the hand for the turn's duration, on the floor as a turn of the wheel alone
(for omr-rt check-wheels with a lifted robot, not a model of the floor).
"""

from __future__ import annotations

import collections
import math
import random

from omr_rt.canbus.cansimple import WheelUnits
from omr_rt.config import FirmwareSimConfig
from omr_rt.control.integration import euler_step
from omr_rt.control.model import RobotModel

HAND_TURN_S = 0.5  # a hand turns a wheel by its amount in this long


class Plant:
    def __init__(self, model: RobotModel, units, cfg: FirmwareSimConfig,
                 initial_pose=(0.0, 0.0, 0.0), initial_velocity=(0.0, 0.0, 0.0)):
        self.model, self.cfg = model, cfg
        self.units = tuple(units) if isinstance(units, (tuple, list)) else (units,) * 3
        self.q = tuple(initial_pose)
        self.qdot = tuple(initial_velocity)
        self.wheel_angles = [0.0, 0.0, 0.0]  # rad at the wheel
        self.air_speeds = [0.0, 0.0, 0.0]  # rad/s, wheels in the air
        self.hand_speeds = [0.0, 0.0, 0.0]  # rad/s a hand turns each wheel at, now
        self.time_s = 0.0
        self._hands: collections.deque = collections.deque()  # (wheel, rad) asked for, not begun
        self._hand_left = [0.0, 0.0, 0.0]  # s of the turn in progress
        self._rng = random.Random(cfg.seed)

    def turn_by_hand(self, wheel: int, turns: float) -> None:
        """Turn ``wheel`` (0, 1, 2) by ``turns`` wheel turns (positive: its push direction) over
        HAND_TURN_S. Thread-safe: the simulator's stdin reader calls it."""
        self._hands.append((wheel, turns * 2 * math.pi))

    def wheel_speeds(self):
        body = (0.0, 0.0, 0.0) if self.cfg.wheels_in_air else self.model.wheel_speeds(self.q[2], self.qdot)
        air, hand = self.air_speeds, self.hand_speeds
        return (body[0] + air[0] + hand[0], body[1] + air[1] + hand[1], body[2] + air[2] + hand[2])

    def advance(self, motor_torques, duration_s: float) -> None:
        """Integrate for duration_s in steps of at most plant_step_s (explicit Euler); ``motor_torques``
        per wheel."""
        steps = max(1, int(math.ceil(duration_s / self.cfg.plant_step_s - 1e-9)))
        dt = duration_s / steps
        model = self.model
        tau = tuple(u.wheel_torque(t) for u, t in zip(self.units, motor_torques))
        while self._hands:
            wheel, angle = self._hands.popleft()
            self.hand_speeds[wheel], self._hand_left[wheel] = angle / HAND_TURN_S, HAND_TURN_S
        in_air = self.cfg.wheels_in_air
        for _ in range(steps):
            speeds = self.wheel_speeds()
            if in_air:
                friction = model.friction.torques(tuple(self.air_speeds))
                for i in range(3):
                    if self._hand_left[i] > 0:
                        self.air_speeds[i] = 0.0  # the hand holds the wheel to its pace
                    else:
                        self.air_speeds[i] += dt * (tau[i] - friction[i]) / model.wheel_inertia_kg_m2
            else:
                self.q, self.qdot = euler_step(model, self.q, self.qdot, tau, dt)
            for i in range(3):
                self.wheel_angles[i] += dt * speeds[i]
                if self._hand_left[i] > 0:
                    self._hand_left[i] -= dt
                    if self._hand_left[i] <= 1e-12:
                        self._hand_left[i], self.hand_speeds[i] = 0.0, 0.0
        self.time_s += duration_s

    def encoder_estimate(self, wheel: int) -> tuple[float, float]:
        """(pos [rev], vel [rev/s]) at the motor of ``wheel`` (0, 1, 2), as the board reports it."""
        units = self.units[wheel]
        pos = units.motor_turns(self.wheel_angles[wheel])
        vel = units.motor_turns(self.wheel_speeds()[wheel])
        cpr = self.cfg.encoder_cpr
        if cpr:
            pos = math.floor(pos * cpr) / cpr
        if self.cfg.velocity_noise_rev_s:
            vel += self._rng.gauss(0.0, self.cfg.velocity_noise_rev_s)
        return pos, vel

    def motor_speed(self, wheel: int) -> float:
        """The motor's speed [rev/s] of ``wheel`` (0, 1, 2), noise-free (the board's own physics)."""
        return self.units[wheel].motor_turns(self.wheel_speeds()[wheel])


def plant_units(gear_ratio: float, directions) -> tuple[WheelUnits, ...]:
    return tuple(WheelUnits(gear_ratio, d) for d in directions)
