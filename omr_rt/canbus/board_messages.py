"""CANSimple messages of ODrive 0.6.x beyond the control loop's: version, endpoint access, telemetry.

Get_Version (0x00), RxSdo/TxSdo (0x04/0x05, access to the endpoints of the
firmware's ``flat_endpoints.json``), Get_Iq (0x14), Get_Temperature (0x15),
Get_Bus_Voltage_Current (0x17), Get_Torques (0x1C), Get_Powers (0x1D); the
layouts of ODrive's published 0.6 DBC (``tests/test_cansimple.py`` holds them
against it). Pure bytes <-> values, as :mod:`omr_rt.canbus.cansimple`, which
re-exports them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields
from typing import ClassVar

_F32F32 = struct.Struct("<ff")
_VERSION = struct.Struct("<8B")
_SDO_HEAD = struct.Struct("<BHB")  # opcode (or reserved), endpoint id, reserved


@dataclass(frozen=True)
class GetVersion:
    """0x00, board -> host (answer to an RTR request). Protocol_Version is 2 for CANSimple of 0.6.x;
    hw is product line, version, variant (ODrive S1: 5.x)."""

    protocol_version: int
    hw_major: int
    hw_minor: int
    hw_variant: int
    fw_major: int
    fw_minor: int
    fw_revision: int
    fw_unreleased: int = 0
    CMD: ClassVar[int] = 0x00
    SIZE: ClassVar[int] = 8

    def encode(self) -> bytes:
        return _VERSION.pack(self.protocol_version, self.hw_major, self.hw_minor, self.hw_variant,
                             self.fw_major, self.fw_minor, self.fw_revision, self.fw_unreleased)

    @classmethod
    def decode(cls, data: bytes) -> "GetVersion":
        return cls(*_VERSION.unpack_from(data))

    @property
    def firmware(self) -> tuple[int, int, int]:
        return (self.fw_major, self.fw_minor, self.fw_revision)

    @property
    def fw_version(self) -> str:
        """As flat_endpoints.json's ``fw_version``: "0.6.10"."""
        return f"{self.fw_major}.{self.fw_minor}.{self.fw_revision}"

    @property
    def hw_version(self) -> str:
        """As flat_endpoints.json's ``hw_version``: "5.2.0"."""
        return f"{self.hw_major}.{self.hw_minor}.{self.hw_variant}"


@dataclass(frozen=True)
class RxSdo:
    """0x04, host -> board: read (``value`` empty) or write an endpoint of flat_endpoints.json.
    ``value`` is the endpoint's little-endian bytes (at most 4: bool, u8..u32, i32, float)."""

    opcode: int
    endpoint_id: int
    value: bytes = b""
    CMD: ClassVar[int] = 0x04
    SIZE: ClassVar[int] = 4

    def encode(self) -> bytes:
        return _SDO_HEAD.pack(self.opcode, self.endpoint_id, 0) + self.value

    @classmethod
    def decode(cls, data: bytes) -> "RxSdo":
        opcode, endpoint_id, _ = _SDO_HEAD.unpack_from(data)
        return cls(opcode, endpoint_id, bytes(data[4:8]))


@dataclass(frozen=True)
class TxSdo:
    """0x05, board -> host: the value of an endpoint read by RxSdo (see :class:`RxSdo`)."""

    endpoint_id: int
    value: bytes
    CMD: ClassVar[int] = 0x05
    SIZE: ClassVar[int] = 4

    def encode(self) -> bytes:
        return _SDO_HEAD.pack(0, self.endpoint_id, 0) + self.value

    @classmethod
    def decode(cls, data: bytes) -> "TxSdo":
        return cls(_SDO_HEAD.unpack_from(data)[1], bytes(data[4:8]))


@dataclass(frozen=True)
class _TwoFloats:
    """Board -> host telemetry, cyclic or RTR: two float32."""

    SIZE: ClassVar[int] = 8

    def encode(self) -> bytes:
        return _F32F32.pack(*(getattr(self, f.name) for f in fields(self)))

    @classmethod
    def decode(cls, data: bytes):
        return cls(*_F32F32.unpack_from(data))


@dataclass(frozen=True)
class GetIq(_TwoFloats):
    """0x14: Iq setpoint and measured [A]."""

    iq_setpoint_a: float
    iq_measured_a: float
    CMD: ClassVar[int] = 0x14


@dataclass(frozen=True)
class GetTemperature(_TwoFloats):
    """0x15: FET (inverter) and motor thermistor temperatures [deg C]."""

    fet_temperature_c: float
    motor_temperature_c: float
    CMD: ClassVar[int] = 0x15


@dataclass(frozen=True)
class BusVoltageCurrent(_TwoFloats):
    """0x17 Get_Bus_Voltage_Current: DC bus voltage [V] and the board's current from it [A]."""

    bus_voltage_v: float
    bus_current_a: float
    CMD: ClassVar[int] = 0x17


@dataclass(frozen=True)
class GetTorques(_TwoFloats):
    """0x1C: the board's torque target (after its limits) and its estimate of the motor's torque [N m]."""

    torque_target_nm: float
    torque_estimate_nm: float
    CMD: ClassVar[int] = 0x1C


@dataclass(frozen=True)
class GetPowers(_TwoFloats):
    """0x1D: electrical power into the motor and mechanical power out of it [W]."""

    electrical_power_w: float
    mechanical_power_w: float
    CMD: ClassVar[int] = 0x1D
