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
]


@pytest.mark.parametrize("node, message, frame_id, payload", TABLE)
def test_literal_bytes(node, message, frame_id, payload):
    assert cs.encode(node, message) == (frame_id, bytes.fromhex(payload))
    assert cs.decode(frame_id, bytes.fromhex(payload)) == (node, message)


def test_committed_dbc_is_the_generated_one():
    assert DBC_PATH.read_text() == generate([0, 1, 2])


DBC_NAMES = {0x01: "Heartbeat", 0x02: "Estop", 0x03: "Get_Error", 0x07: "Set_Axis_State",
             0x09: "Get_Encoder_Estimates", 0x0B: "Set_Controller_Mode", 0x0E: "Set_Input_Torque",
             0x16: "Reboot", 0x18: "Clear_Errors"}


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
