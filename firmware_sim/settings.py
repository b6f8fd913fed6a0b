"""The settings a simulated board has, as endpoints of an ODrive ``flat_endpoints.json``.

ODrive publishes, per firmware and board, a ``flat_endpoints.json``:
``{"fw_version": ..., "hw_version": ..., "endpoints": {path: {"id", "type",
"access"}}}``; RxSdo/TxSdo (0x04/0x05) read and write an endpoint by its id.
firmware-sim implements the endpoints below (ODrive 0.6 names), with ids of
its own: :func:`flat_endpoints` writes its file in ODrive's format
(``python -m firmware_sim.settings > endpoints.json``), which is what omr-rt
reads for a real board's file. Pure.
"""

from __future__ import annotations

import json
import sys

from omr_rt.boards.board_settings import (CURRENT_LIMIT, TORQUE_CONSTANT, VEL_GAIN, VEL_LIMIT, WATCHDOG,
                                          WATCHDOG_TIMEOUT, wanted_settings)
from omr_rt.config import Config

# path, type, access; ids follow in order from FIRST_ID
ENDPOINTS = (
    ("vbus_voltage", "float", "r"),
    ("ibus", "float", "r"),
    ("config.dc_bus_undervoltage_trip_level", "float", "rw"),
    ("axis0.config.can.node_id", "uint32", "rw"),
    ("axis0.config.can.heartbeat_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.encoder_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.iq_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.error_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.temperature_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.bus_voltage_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.torques_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.can.powers_msg_rate_ms", "uint32", "rw"),
    ("axis0.config.enable_watchdog", "bool", "rw"),
    ("axis0.config.watchdog_timeout", "float", "rw"),
    ("axis0.controller.config.enable_torque_mode_vel_limit", "bool", "rw"),
    ("axis0.controller.config.vel_limit", "float", "rw"),
    ("axis0.controller.config.vel_gain", "float", "rw"),
    ("axis0.config.motor.torque_constant", "float", "rw"),
    ("axis0.config.motor.current_soft_max", "float", "rw"),
)
FIRST_ID = 100
IDS = {path: FIRST_ID + k for k, (path, _, _) in enumerate(ENDPOINTS)}
WRITABLE = {path for path, _, access in ENDPOINTS if "w" in access}
# the cyclic messages' rate settings, by CANSimple command id
RATE_SETTINGS = {0x01: "axis0.config.can.heartbeat_msg_rate_ms", 0x09: "axis0.config.can.encoder_msg_rate_ms",
                 0x14: "axis0.config.can.iq_msg_rate_ms", 0x03: "axis0.config.can.error_msg_rate_ms",
                 0x15: "axis0.config.can.temperature_msg_rate_ms", 0x17: "axis0.config.can.bus_voltage_msg_rate_ms",
                 0x1C: "axis0.config.can.torques_msg_rate_ms", 0x1D: "axis0.config.can.powers_msg_rate_ms"}


def initial_settings(config: Config, node_id: int) -> dict:
    """A board's saved settings: what the daemon wants of every board for this config
    (:func:`omr_rt.boards.board_settings.wanted_settings`: the cyclic rates, the watchdog, the
    limiter off), so that only a fault (a misconfiguration) makes them differ; with the node id,
    firmware-sim's own watchdog ([firmware_sim] watchdog_timeout_s, 0: off) and its electrics."""
    sim = config.firmware_sim
    settings = wanted_settings(config)
    settings.update({
        "config.dc_bus_undervoltage_trip_level": sim.power.undervoltage_trip_v,
        "axis0.config.can.node_id": node_id,
        WATCHDOG: sim.watchdog_timeout_s > 0,
        WATCHDOG_TIMEOUT: sim.watchdog_timeout_s,
        VEL_LIMIT: 10.0,  # rev/s
        VEL_GAIN: 0.167,  # N m / (rev/s)
        TORQUE_CONSTANT: sim.power.torque_constant_nm_per_a,
        CURRENT_LIMIT: sim.torque_limit_nm / sim.power.torque_constant_nm_per_a,
    })
    return settings


def flat_endpoints(fw_version: str, hw_version: str) -> dict:
    """The endpoint list in the format of ODrive's flat_endpoints.json."""
    return {"fw_version": fw_version, "hw_version": hw_version,
            "endpoints": {path: {"id": IDS[path], "type": kind, "access": access}
                          for path, kind, access in ENDPOINTS}}


def main() -> int:
    from omr_rt import config as config_mod

    config = config_mod.load(sys.argv[1] if len(sys.argv) > 1 else None)
    sim = config.firmware_sim
    json.dump(flat_endpoints(sim.firmware_version, sim.hardware_version), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
