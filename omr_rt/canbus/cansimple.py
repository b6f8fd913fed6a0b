"""ODrive CANSimple (firmware 0.6.x profile): pure bytes <-> values.

No python-can in here (after moteus' ``multiplex.py``): a frame is an 11-bit
arbitration id, a payload and an RTR flag; python-can messages are made only
at the transport seam (:mod:`omr_rt.daemon.hardware`, :mod:`firmware_sim.board`).

Ids are ``node_id << 5 | cmd_id``. All values little-endian; positions in
turns (rev), velocities in rev/s, torques in N m at the motor. A payload
longer than the bytes used is accepted (ODrive's own examples send
Set_Axis_State with 4 bytes, others with 8); a shorter one is a
:class:`~omr_rt.errors.ProtocolError`. The frame layout is also in
``config/odrive-cansimple.dbc``; ``tests/test_cansimple.py`` holds the two
against each other.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import ClassVar

from ..errors import ProtocolError

# the board telemetry, version and endpoint access (board_messages) and the enums with their names
# (odrive_enums) are re-exported here, where callers look for every message and number
from .board_messages import (BusVoltageCurrent, GetIq, GetPowers, GetTemperature, GetTorques,  # noqa: F401
                             GetVersion, RxSdo, TxSdo)
from .odrive_enums import (AxisError, AxisState, ControlMode, InputMode, ProcedureResult,  # noqa: F401
                           RebootAction, SdoOpcode)


def arbitration_id(node_id: int, cmd_id: int) -> int:
    return (node_id << 5) | cmd_id


def split_id(arbitration_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit id."""
    return arbitration_id >> 5, arbitration_id & 0x1F


# -- messages --------------------------------------------------------------------

_U32 = struct.Struct("<I")
_U32U32 = struct.Struct("<II")
_F32 = struct.Struct("<f")
_F32F32 = struct.Struct("<ff")
_U8 = struct.Struct("<B")
_HEARTBEAT = struct.Struct("<IBBB")
ENCODER_LAYOUT = _F32F32  # Get_Encoder_Estimates: pos, vel (for the host's hot path)
TORQUE_LAYOUT = _F32  # Set_Input_Torque


@dataclass(frozen=True)
class Heartbeat:
    """0x01, board -> host, cyclic."""

    axis_error: int
    axis_state: int
    procedure_result: int = ProcedureResult.SUCCESS
    trajectory_done: bool = True
    CMD: ClassVar[int] = 0x01
    SIZE: ClassVar[int] = 7

    def encode(self) -> bytes:
        return _HEARTBEAT.pack(self.axis_error, self.axis_state, self.procedure_result,
                               1 if self.trajectory_done else 0) + b"\x00"

    @classmethod
    def decode(cls, data: bytes) -> "Heartbeat":
        error, state, result, done = _HEARTBEAT.unpack_from(data)
        return cls(error, state, result, bool(done & 1))


@dataclass(frozen=True)
class Estop:
    """0x02, host -> board: disarm with ESTOP_REQUESTED."""

    CMD: ClassVar[int] = 0x02
    SIZE: ClassVar[int] = 0

    def encode(self) -> bytes:
        return b""

    @classmethod
    def decode(cls, data: bytes) -> "Estop":
        return cls()


@dataclass(frozen=True)
class ErrorStatus:
    """0x03 Get_Error, board -> host (answer to an RTR request)."""

    active_errors: int
    disarm_reason: int
    CMD: ClassVar[int] = 0x03
    SIZE: ClassVar[int] = 8

    def encode(self) -> bytes:
        return _U32U32.pack(self.active_errors, self.disarm_reason)

    @classmethod
    def decode(cls, data: bytes) -> "ErrorStatus":
        return cls(*_U32U32.unpack_from(data))


@dataclass(frozen=True)
class SetAxisState:
    """0x07, host -> board."""

    requested_state: int
    CMD: ClassVar[int] = 0x07
    SIZE: ClassVar[int] = 4

    def encode(self) -> bytes:
        return _U32.pack(self.requested_state)

    @classmethod
    def decode(cls, data: bytes) -> "SetAxisState":
        return cls(_U32.unpack_from(data)[0])


@dataclass(frozen=True)
class EncoderEstimates:
    """0x09, board -> host, cyclic or RTR. pos [rev], vel [rev/s] at the motor."""

    pos_rev: float
    vel_rev_s: float
    CMD: ClassVar[int] = 0x09
    SIZE: ClassVar[int] = 8

    def encode(self) -> bytes:
        return _F32F32.pack(self.pos_rev, self.vel_rev_s)

    @classmethod
    def decode(cls, data: bytes) -> "EncoderEstimates":
        return cls(*_F32F32.unpack_from(data))


@dataclass(frozen=True)
class SetControllerMode:
    """0x0B, host -> board."""

    control_mode: int
    input_mode: int
    CMD: ClassVar[int] = 0x0B
    SIZE: ClassVar[int] = 8

    def encode(self) -> bytes:
        return _U32U32.pack(self.control_mode, self.input_mode)

    @classmethod
    def decode(cls, data: bytes) -> "SetControllerMode":
        return cls(*_U32U32.unpack_from(data))


@dataclass(frozen=True)
class SetInputTorque:
    """0x0E, host -> board. torque [N m] at the motor, float32."""

    torque_nm: float
    CMD: ClassVar[int] = 0x0E
    SIZE: ClassVar[int] = 4

    def encode(self) -> bytes:
        return _F32.pack(self.torque_nm)

    @classmethod
    def decode(cls, data: bytes) -> "SetInputTorque":
        return cls(_F32.unpack_from(data)[0])


@dataclass(frozen=True)
class Reboot:
    """0x16, host -> board. action 0: reboot."""

    action: int = 0
    CMD: ClassVar[int] = 0x16
    SIZE: ClassVar[int] = 1

    def encode(self) -> bytes:
        return _U8.pack(self.action)

    @classmethod
    def decode(cls, data: bytes) -> "Reboot":
        return cls(_U8.unpack_from(data)[0])


@dataclass(frozen=True)
class ClearErrors:
    """0x18, host -> board. identify: blink the LED (ignored by the simulator)."""

    identify: int = 0
    CMD: ClassVar[int] = 0x18
    SIZE: ClassVar[int] = 1

    def encode(self) -> bytes:
        return _U8.pack(self.identify)

    @classmethod
    def decode(cls, data: bytes) -> "ClearErrors":
        # ODrive's ROS plugin sends Clear_Errors with no payload: identify defaults to 0
        return cls(_U8.unpack_from(data)[0] if data else 0)


MESSAGES = {cls.CMD: cls for cls in (GetVersion, Heartbeat, Estop, ErrorStatus, RxSdo, TxSdo, SetAxisState,
                                     EncoderEstimates, SetControllerMode, SetInputTorque, GetIq, GetTemperature,
                                     Reboot, BusVoltageCurrent, ClearErrors, GetTorques, GetPowers)}
# what the boards tell beyond heartbeats and estimates (cyclic or RTR), by command id
TELEMETRY = (ErrorStatus, GetIq, GetTemperature, BusVoltageCurrent, GetTorques, GetPowers)
MIN_PAYLOAD = {cmd: (0 if cls is ClearErrors else cls.SIZE) for cmd, cls in MESSAGES.items()}


def encode(node_id: int, message) -> tuple[int, bytes]:
    """(arbitration id, payload) of ``message`` for ``node_id``."""
    return arbitration_id(node_id, message.CMD), message.encode()


def decode(arbitration_id: int, data: bytes):
    """(node_id, message) of a data frame; ProtocolError if unknown or too short."""
    node, cmd = split_id(arbitration_id)
    cls = MESSAGES.get(cmd)
    if cls is None:
        raise ProtocolError(f"unknown CANSimple command 0x{cmd:02X} (id 0x{arbitration_id:03X})")
    if len(data) < MIN_PAYLOAD[cmd]:
        raise ProtocolError(
            f"{cls.__name__} for node {node} needs {MIN_PAYLOAD[cmd]} bytes, got {len(data)}")
    return node, cls.decode(bytes(data))


# -- units at the boundary -------------------------------------------------------

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class WheelUnits:
    """Motor units on the wire <-> wheel units inside (rad, rad/s, N m) for one wheel.

    ``gear_ratio`` is motor turns per wheel turn; ``direction`` -1 for a motor
    mounted the other way round ([can] wheel_directions). Real-time safe.
    """

    gear_ratio: float = 1.0
    direction: int = 1

    def wheel_angle(self, pos_rev: float) -> float:
        return self.direction * pos_rev * TWO_PI / self.gear_ratio

    def wheel_speed(self, vel_rev_s: float) -> float:
        return self.direction * vel_rev_s * TWO_PI / self.gear_ratio

    def motor_turns(self, wheel_angle_rad: float) -> float:
        return self.direction * wheel_angle_rad * self.gear_ratio / TWO_PI

    def motor_torque(self, wheel_torque_nm: float) -> float:
        return self.direction * wheel_torque_nm / self.gear_ratio

    def wheel_torque(self, motor_torque_nm: float) -> float:
        return self.direction * motor_torque_nm * self.gear_ratio


def wheel_units(gear_ratio: float, directions) -> tuple[WheelUnits, ...]:
    """Per wheel, in wheel order."""
    return tuple(WheelUnits(gear_ratio, d) for d in directions)
