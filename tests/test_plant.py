"""The simulated plant's friction and encoder realism options (all off by default)."""

import math
import statistics

from omr_rt.canbus.cansimple import WheelUnits
from omr_rt.config import FirmwareSimConfig, RobotConfig
from omr_rt.control.model import RobotModel
from firmware_sim.plant import Plant

MODEL = RobotModel.from_config(RobotConfig())


def spinning(cfg, phidot=1.0, viscous=(0.0, 0.0, 0.0), coulomb=(0.0, 0.0, 0.0)):
    model = RobotModel.from_config(RobotConfig(viscous_friction_nm_s_per_rad=viscous, coulomb_friction_nm=coulomb))
    return Plant(model, WheelUnits(1.0), cfg, initial_velocity=(0.0, 0.0, phidot))


def test_defaults_are_exact():
    plant = spinning(FirmwareSimConfig())
    plant.advance((0.0, 0.0, 0.0), 0.1)
    pos, vel = plant.encoder_estimate(0)
    wheel_speed = MODEL.wheel_speeds(plant.q[2], plant.qdot)[0]
    assert vel == wheel_speed / (2 * math.pi)
    assert pos == plant.wheel_angles[0] / (2 * math.pi)


def test_counts_per_revolution_quantise_the_position():
    plant = spinning(FirmwareSimConfig(encoder_cpr=8192))
    plant.advance((0.0, 0.0, 0.0), 0.0123)
    pos, _ = plant.encoder_estimate(1)
    exact = plant.wheel_angles[1] / (2 * math.pi)
    assert pos * 8192 == int(pos * 8192)  # a whole number of counts
    assert 0 <= exact - pos < 1 / 8192


def test_velocity_noise_has_the_configured_spread_and_repeats():
    cfg = FirmwareSimConfig(velocity_noise_rev_s=0.02, seed=7)
    a, b = spinning(cfg), spinning(cfg)
    samples = [a.encoder_estimate(2)[1] for _ in range(4000)]
    assert samples == [b.encoder_estimate(2)[1] for _ in range(4000)]  # seeded: runs repeat
    assert 0.018 < statistics.stdev(samples) < 0.022


def test_viscous_friction_slows_a_free_spin():
    b = 0.001  # N m s/rad: a decay rate of about 1.3/s, where 1 ms Euler matches exp() to 0.1 %
    free, braked = spinning(FirmwareSimConfig()), spinning(FirmwareSimConfig(), viscous=(b, b, b))
    for plant in (free, braked):
        plant.advance((0.0, 0.0, 0.0), 1.0)
    assert free.qdot[2] == 1.0  # no torque, no friction: it spins on
    # each wheel's torque -b thetadot gives phiddot = -3 (L/r)^2 b phidot / M33
    rate = 3 * (0.287 / 0.0625) ** 2 * b / MODEL.inertia_diagonal[2]
    assert abs(braked.qdot[2] / math.exp(-rate * 1.0) - 1) < 0.01


def test_coulomb_friction_brakes_a_spin_at_a_constant_rate_then_holds_it_near_zero():
    c = 0.01  # N m per wheel: phiddot = -3 (L/r) c / M33 while the wheels turn
    plant = spinning(FirmwareSimConfig(), coulomb=(c, c, c))
    rate = 3 * (0.287 / 0.0625) * c / MODEL.inertia_diagonal[2]  # about 2.8 rad/s^2
    plant.advance((0.0, 0.0, 0.0), 0.2)
    assert abs(plant.qdot[2] - (1.0 - rate * 0.2)) < 1e-9  # Euler is exact for a constant deceleration
    plant.advance((0.0, 0.0, 0.0), 1.0)  # stopped after 1/rate = 0.36 s: sign(0) = 0, no stiction
    assert abs(plant.qdot[2]) <= rate * 0.001 + 1e-12  # within one step of zero


def test_friction_is_per_wheel():
    b = (0.0, 0.002, 0.0)  # only wheel 2 brakes: the spin picks up a translation
    plant = spinning(FirmwareSimConfig(), viscous=b)
    plant.advance((0.0, 0.0, 0.0), 0.1)
    assert plant.qdot[2] < 1.0 and math.hypot(plant.qdot[0], plant.qdot[1]) > 1e-4
