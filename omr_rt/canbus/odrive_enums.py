"""ODrive's numbers (firmware 0.6.x) and their names, after ODrive's published enums.

The names are ODrive's own (``ODrive.Error``, ``ODrive.Axis.AxisState``, ...
in its interface definition, the ``VAL_`` tables of its 0.6 DBC), so that a
fault message says ``WATCHDOG_TIMER_EXPIRED`` where a user would otherwise
look up ``0x01000000``. Pure.
"""

from __future__ import annotations


class AxisState:
    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8


class ControlMode:
    VOLTAGE = 0
    TORQUE_CONTROL = 1
    VELOCITY = 2
    POSITION = 3


class InputMode:
    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    TORQUE_RAMP = 6


class ProcedureResult:
    SUCCESS = 0
    BUSY = 1
    CANCELLED = 2
    DISARMED = 3


class RebootAction:
    """Reboot (0x16) Action: 1 saves the configuration to flash, then reboots."""

    REBOOT = 0
    SAVE_CONFIGURATION = 1
    ERASE_CONFIGURATION = 2


class SdoOpcode:
    """RxSdo (0x04) Opcode."""

    READ = 0
    WRITE = 1


class AxisError:
    """``ODrive.Error`` bits: the heartbeat's Axis_Error, Get_Error's Active_Errors and Disarm_Reason."""

    INITIALIZING = 0x00000001
    SYSTEM_LEVEL = 0x00000002
    TIMING_ERROR = 0x00000004
    MISSING_ESTIMATE = 0x00000008
    BAD_CONFIG = 0x00000010
    DRV_FAULT = 0x00000020
    MISSING_INPUT = 0x00000040
    DC_BUS_OVER_VOLTAGE = 0x00000100
    DC_BUS_UNDER_VOLTAGE = 0x00000200
    DC_BUS_OVER_CURRENT = 0x00000400
    DC_BUS_OVER_REGEN_CURRENT = 0x00000800
    CURRENT_LIMIT_VIOLATION = 0x00001000
    MOTOR_OVER_TEMP = 0x00002000
    INVERTER_OVER_TEMP = 0x00004000
    VELOCITY_LIMIT_VIOLATION = 0x00008000
    POSITION_LIMIT_VIOLATION = 0x00010000
    WATCHDOG_TIMER_EXPIRED = 0x01000000
    ESTOP_REQUESTED = 0x02000000
    SPINOUT_DETECTED = 0x04000000
    BRAKE_RESISTOR_DISARMED = 0x08000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


def _names(cls) -> dict[int, str]:
    return {value: name for name, value in vars(cls).items() if name.isupper()}


ERROR_BITS = _names(AxisError)
AXIS_STATE_NAMES = _names(AxisState)


def error_names(bits: int) -> str:
    """``ODrive.Error`` bits by name, joined by '|': "NONE" for 0; an unknown bit as its hex."""
    if not bits:
        return "NONE"
    names = [name for bit, name in sorted(ERROR_BITS.items()) if bits & bit]
    unknown = bits & ~sum(ERROR_BITS)
    if unknown:
        names.append(f"0x{unknown:08X}")
    return "|".join(names)


def describe_error(bits: int) -> str:
    """Names and the raw value: ``DC_BUS_UNDER_VOLTAGE (0x00000200)``."""
    return f"{error_names(bits)} (0x{bits:08X})"


def axis_state_name(state: int) -> str:
    return AXIS_STATE_NAMES.get(state, f"state {state}")
