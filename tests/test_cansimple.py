"""The codec against literal byte tables, against the DBC (through cantools), and fuzzed."""

import math
import struct
from pathlib import Path

import cantools
import pytest
from hypothesis import given, strategies as st

from omr_rt.canbus import cansimple as cs
from omr_rt.canbus.dbc import generate
from omr_rt.errors import ProtocolError

DBC_PATH = Path(__file__).resolve().parent.parent / "config" / "odrive-cansimple.dbc"
DB = cantools.database.load_file(DBC_PATH)
# ODrive's own 0.6.10 DBC (node 0), an independent statement of the layouts (tests/fixtures/README.md)
ODRIVE_DB = cantools.database.load_file(Path(__file__).resolve().parent / "fixtures" / "odrive-cansimple-0.6.10-axis0.dbc")

# (node, message, id, payload hex) -- written out by hand from the protocol notes
TABLE = [
    (0, cs.Heartbeat(0, cs.AxisState.IDLE, 0, True), 0x001, "0000000001000100"),
    (1, cs.Heartbeat(cs.AxisError.WATCHDOG_TIMER_EXPIRED, 1, 3, False), 0x021, "0000000101030000"),
    (2, cs.Estop(), 0x042, ""),
    (0, cs.ErrorStatus(0x200, 0x02000000), 0x003, "0002000000000002"),
    (1, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL), 0x027, "08000000"),
    (2, cs.EncoderEstimates(1.5, -2.0), 0x049, "0000c03f000000c0"),
    (0, cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH), 0x00B, "0100000001000000"),
    (1, cs.SetInputTorque(0.25), 0x02E, "0000803e"),
    (2, cs.Reboot(0), 0x056, "00"),
    (0, cs.ClearErrors(0), 0x018, "00"),
    (1, cs.GetVersion(2, 5, 2, 0, 0, 6, 10, 0), 0x020, "0205020000060a00"),
    (0, cs.RxSdo(cs.SdoOpcode.READ, 0x0123), 0x004, "00230100"),
    (2, cs.RxSdo(cs.SdoOpcode.WRITE, 0x0102, bytes.fromhex("cdcccc3d")), 0x044, "01020100cdcccc3d"),
    (1, cs.TxSdo(0x0123, bytes.fromhex("01000000")), 0x025, "0023010001000000"),
    (0, cs.GetIq(2.5, -1.0), 0x014, "00002040000080bf"),
    (1, cs.GetTemperature(40.0, 85.5), 0x035, "000020420000ab42"),
    (2, cs.BusVoltageCurrent(24.0, 1.5), 0x057, "0000c0410000c03f"),
    (0, cs.GetTorques(0.5, 0.25), 0x01C, "0000003f0000803e"),
    (1, cs.GetPowers(-8.0, 3.0), 0x03D, "000000c100004040"),
]


@pytest.mark.parametrize("node, message, frame_id, payload", TABLE)
def test_literal_bytes(node, message, frame_id, payload):
    assert cs.encode(node, message) == (frame_id, bytes.fromhex(payload))
    assert cs.decode(frame_id, bytes.fromhex(payload)) == (node, message)


def test_committed_dbc_is_the_generated_one():
    assert DBC_PATH.read_text() == generate([0, 1, 2])


DBC_NAMES = {0x00: "Get_Version", 0x01: "Heartbeat", 0x02: "Estop", 0x03: "Get_Error", 0x04: "RxSdo",
             0x05: "TxSdo", 0x07: "Set_Axis_State", 0x09: "Get_Encoder_Estimates", 0x0B: "Set_Controller_Mode",
             0x0E: "Set_Input_Torque", 0x14: "Get_Iq", 0x15: "Get_Temperature", 0x16: "Reboot",
             0x17: "Get_Bus_Voltage_Current", 0x18: "Clear_Errors", 0x1C: "Get_Torques", 0x1D: "Get_Powers"}


def test_dbc_has_exactly_the_codec_frames():
    expected = {cs.arbitration_id(n, cmd) for n in (0, 1, 2) for cmd in cs.MESSAGES}
    assert {m.frame_id for m in DB.messages} == expected
    for m in DB.messages:
        node, cmd = cs.split_id(m.frame_id)
        assert m.name == f"Axis{node}_{DBC_NAMES[cmd]}"
        assert m.length >= cs.MIN_PAYLOAD[cmd]


@pytest.mark.parametrize("node, message, frame_id, payload", TABLE)
def test_dbc_decodes_what_the_codec_encodes(node, message, frame_id, payload):
    frame_id, data = cs.encode(node, message)
    dbc_message = DB.get_message_by_frame_id(frame_id)
    decoded = dbc_message.decode(data.ljust(dbc_message.length, b"\0"), decode_choices=False)
    reencoded = dbc_message.encode(decoded)
    assert reencoded[: len(data)] == data


u32 = st.integers(0, 2**32 - 1)
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@given(f32, f32, st.sampled_from([0, 1, 2]))
def test_encoder_estimates_agree_with_dbc(pos, vel, node):
    frame_id, data = cs.encode(node, cs.EncoderEstimates(pos, vel))
    decoded = DB.decode_message(frame_id, data)
    assert decoded["Pos_Estimate"] == pos and decoded["Vel_Estimate"] == vel
    assert DB.encode_message(frame_id, {"Pos_Estimate": pos, "Vel_Estimate": vel}) == data


@given(u32, st.integers(0, 255), st.integers(0, 255), st.booleans())
def test_heartbeat_agrees_with_dbc(error, state, result, done):
    frame_id, data = cs.encode(1, cs.Heartbeat(error, state, result, done))
    decoded = DB.decode_message(frame_id, data, decode_choices=False)
    assert (decoded["Axis_Error"], decoded["Axis_State"], decoded["Procedure_Result"],
            decoded["Trajectory_Done_Flag"]) == (error, state, result, int(done))


@given(f32)
def test_torque_agrees_with_dbc(torque):
    frame_id, data = cs.encode(2, cs.SetInputTorque(torque))
    assert DB.decode_message(frame_id, data)["Input_Torque"] == torque


def test_longer_payload_accepted_shorter_refused():
    assert cs.decode(0x007, bytes.fromhex("0800000000000000"))[1] == cs.SetAxisState(8)
    with pytest.raises(ProtocolError, match="needs 8 bytes, got 5"):
        cs.decode(0x009, b"\0" * 5)
    with pytest.raises(ProtocolError, match="unknown CANSimple command 0x1F"):
        cs.decode(0x01F, b"")


@given(st.integers(0, 0x7FF), st.binary(max_size=8))
def test_fuzzed_frames_decode_or_raise_protocol_error(frame_id, data):
    try:
        node, message = cs.decode(frame_id, data)
    except ProtocolError:
        return
    assert node == frame_id >> 5 and message.CMD == frame_id & 0x1F


def test_units_at_the_boundary():
    units = cs.WheelUnits(gear_ratio=4.0)
    assert math.isclose(units.wheel_angle(4.0), 2 * math.pi)
    assert math.isclose(units.wheel_speed(2.0), math.pi)
    assert math.isclose(units.motor_torque(2.0), 0.5)
    assert math.isclose(units.motor_turns(units.wheel_angle(1.234)), 1.234)
    assert struct.unpack("<f", cs.SetInputTorque(units.motor_torque(1.0)).encode())[0] == 0.25


# -- against ODrive's published 0.6.10 DBC -------------------------------------------------------

def _layout(signal):
    return (signal.start, signal.length, signal.byte_order, signal.is_float,
            signal.is_signed or signal.is_float)  # ODrive's DBC marks its floats unsigned: only is_float counts


@pytest.mark.parametrize("cmd", sorted(DBC_NAMES))
def test_our_dbc_has_odrives_layouts(cmd):
    """Every signal of every frame we describe is where ODrive's 0.6.10 DBC puts it, with its name, size
    and type; the lengths agree but for the two we send shorter (Set_Axis_State, and Set_Input_Torque
    with torque_frame_bytes = 4: ODrive's DBC says 8, which firmware accepts both is the user's to confirm)."""
    ours = DB.get_message_by_frame_id(cmd)
    theirs = ODRIVE_DB.get_message_by_frame_id(cmd)
    assert theirs.name == ours.name == f"Axis0_{DBC_NAMES[cmd]}"
    assert {s.name: _layout(s) for s in ours.signals} == {s.name: _layout(s) for s in theirs.signals}
    if cmd in (cs.SetAxisState.CMD, cs.SetInputTorque.CMD):
        assert (ours.length, theirs.length) == (4, 8)
    else:
        assert ours.length == theirs.length


@pytest.mark.parametrize("node, message, frame_id, payload", TABLE)
def test_odrives_dbc_decodes_what_the_codec_encodes(node, message, frame_id, payload):
    """Node 0's frames through ODrive's DBC: the values (and, where the DBC knows the type, the
    floats) come back as the codec wrote them."""
    frame_id, data = cs.encode(0, message)
    theirs = ODRIVE_DB.get_message_by_frame_id(frame_id)
    decoded = theirs.decode(data.ljust(theirs.length, b"\0"), decode_choices=False, allow_truncated=True)
    assert theirs.encode(decoded, strict=False)[: len(data)] == data


def test_the_telemetry_values_by_odrives_signal_names():
    cases = [(cs.GetIq(2.5, -1.0), {"Iq_Setpoint": 2.5, "Iq_Measured": -1.0}),
             (cs.GetTemperature(40.0, 85.5), {"FET_Temperature": 40.0, "Motor_Temperature": 85.5}),
             (cs.BusVoltageCurrent(24.0, 1.5), {"Bus_Voltage": 24.0, "Bus_Current": 1.5}),
             (cs.GetTorques(0.5, 0.25), {"Torque_Target": 0.5, "Torque_Estimate": 0.25}),
             (cs.GetPowers(-8.0, 3.0), {"Electrical_Power": -8.0, "Mechanical_Power": 3.0}),
             (cs.GetVersion(2, 5, 2, 0, 0, 6, 10, 1), {"Protocol_Version": 2, "Hw_Version_Major": 5,
                                                       "Fw_Version_Minor": 6, "Fw_Version_Revision": 10,
                                                       "Fw_Version_Unreleased": 1}),
             (cs.RxSdo(cs.SdoOpcode.WRITE, 0x0102, bytes.fromhex("01000000")),
              {"Opcode": 1, "Endpoint_ID": 0x0102, "Value": 1}),
             (cs.ErrorStatus(cs.AxisError.WATCHDOG_TIMER_EXPIRED, cs.AxisError.DC_BUS_UNDER_VOLTAGE),
              {"Active_Errors": 0x01000000, "Disarm_Reason": 0x200})]
    for message, expected in cases:
        frame_id, data = cs.encode(0, message)
        decoded = ODRIVE_DB.decode_message(frame_id, data, decode_choices=False)
        assert {k: decoded[k] for k in expected} == expected, message


def test_error_names_are_odrives():
    """Our names for the error bits and axis states are the VAL_ tables of ODrive's DBC."""
    from omr_rt.canbus.odrive_enums import AXIS_STATE_NAMES, ERROR_BITS, describe_error, error_names

    heartbeat = ODRIVE_DB.get_message_by_frame_id(cs.Heartbeat.CMD)
    theirs = {int(v): str(n) for v, n in heartbeat.get_signal_by_name("Axis_Error").choices.items()}
    assert ERROR_BITS == {v: n for v, n in theirs.items() if v}
    states = {int(v): str(n) for v, n in heartbeat.get_signal_by_name("Axis_State").choices.items()}
    assert all(states[v] == n for v, n in AXIS_STATE_NAMES.items())
    assert error_names(0) == "NONE"
    assert error_names(0x01000200) == "DC_BUS_UNDER_VOLTAGE|WATCHDOG_TIMER_EXPIRED"
    assert describe_error(0x200) == "DC_BUS_UNDER_VOLTAGE (0x00000200)"
    assert error_names(0x80000000) == "0x80000000"
