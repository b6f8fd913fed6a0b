"""Write the DBC that describes exactly the CANSimple frames omr-rt uses.

``python -m omr_rt.canbus.dbc --nodes 0 1 2 > config/odrive-cansimple.dbc``. The
committed file is checked against this generator, and the codec against the
file (through cantools), by ``tests/test_cansimple.py``.
"""

from __future__ import annotations

import argparse
import sys

from .cansimple import arbitration_id

# cmd, name, length, sender, signals: (name, start bit, bits, signed/float, unit, receiver)
FRAMES = [
    (0x00, "Get_Version", 8, "board", [("Protocol_Version", 0, 8, "u", ""), ("Hw_Version_Major", 8, 8, "u", ""),
                                       ("Hw_Version_Minor", 16, 8, "u", ""), ("Hw_Version_Variant", 24, 8, "u", ""),
                                       ("Fw_Version_Major", 32, 8, "u", ""), ("Fw_Version_Minor", 40, 8, "u", ""),
                                       ("Fw_Version_Revision", 48, 8, "u", ""),
                                       ("Fw_Version_Unreleased", 56, 8, "u", "")]),
    (0x01, "Heartbeat", 8, "board", [("Axis_Error", 0, 32, "u", ""), ("Axis_State", 32, 8, "u", ""),
                                     ("Procedure_Result", 40, 8, "u", ""), ("Trajectory_Done_Flag", 48, 1, "u", "")]),
    (0x02, "Estop", 0, "host", []),
    (0x03, "Get_Error", 8, "board", [("Active_Errors", 0, 32, "u", ""), ("Disarm_Reason", 32, 32, "u", "")]),
    # the value's type is the endpoint's (flat_endpoints.json): raw u32 here, as in ODrive's DBC
    (0x04, "RxSdo", 8, "host", [("Opcode", 0, 8, "u", ""), ("Endpoint_ID", 8, 16, "u", ""),
                                ("Reserved", 24, 8, "u", ""), ("Value", 32, 32, "u", "")]),
    (0x05, "TxSdo", 8, "board", [("Reserved0", 0, 8, "u", ""), ("Endpoint_ID", 8, 16, "u", ""),
                                 ("Reserved1", 24, 8, "u", ""), ("Value", 32, 32, "u", "")]),
    (0x07, "Set_Axis_State", 4, "host", [("Axis_Requested_State", 0, 32, "u", "")]),
    (0x09, "Get_Encoder_Estimates", 8, "board", [("Pos_Estimate", 0, 32, "f", "rev"), ("Vel_Estimate", 32, 32, "f", "rev/s")]),
    (0x0B, "Set_Controller_Mode", 8, "host", [("Control_Mode", 0, 32, "u", ""), ("Input_Mode", 32, 32, "u", "")]),
    (0x0E, "Set_Input_Torque", 4, "host", [("Input_Torque", 0, 32, "f", "Nm")]),
    (0x14, "Get_Iq", 8, "board", [("Iq_Setpoint", 0, 32, "f", "A"), ("Iq_Measured", 32, 32, "f", "A")]),
    (0x15, "Get_Temperature", 8, "board", [("FET_Temperature", 0, 32, "f", "deg C"),
                                           ("Motor_Temperature", 32, 32, "f", "deg C")]),
    (0x16, "Reboot", 1, "host", [("Action", 0, 8, "u", "")]),
    (0x17, "Get_Bus_Voltage_Current", 8, "board", [("Bus_Voltage", 0, 32, "f", "V"), ("Bus_Current", 32, 32, "f", "A")]),
    (0x18, "Clear_Errors", 1, "host", [("Identify", 0, 8, "u", "")]),
    (0x1C, "Get_Torques", 8, "board", [("Torque_Target", 0, 32, "f", "Nm"), ("Torque_Estimate", 32, 32, "f", "Nm")]),
    (0x1D, "Get_Powers", 8, "board", [("Electrical_Power", 0, 32, "f", "W"), ("Mechanical_Power", 32, 32, "f", "W")]),
]
CHOICES = {
    "Axis_State": {0: "UNDEFINED", 1: "IDLE", 3: "FULL_CALIBRATION_SEQUENCE", 8: "CLOSED_LOOP_CONTROL"},
    "Axis_Requested_State": {0: "UNDEFINED", 1: "IDLE", 3: "FULL_CALIBRATION_SEQUENCE", 8: "CLOSED_LOOP_CONTROL"},
    "Procedure_Result": {0: "SUCCESS", 1: "BUSY", 2: "CANCELLED", 3: "DISARMED"},
    "Control_Mode": {0: "VOLTAGE_CONTROL", 1: "TORQUE_CONTROL", 2: "VELOCITY_CONTROL", 3: "POSITION_CONTROL"},
    "Input_Mode": {0: "INACTIVE", 1: "PASSTHROUGH", 2: "VEL_RAMP", 6: "TORQUE_RAMP"},
    "Opcode": {0: "READ", 1: "WRITE"},
    "Action": {0: "reboot", 1: "save_configuration", 2: "erase_configuration"},
}


def generate(node_ids) -> str:
    boards = [f"ODrive_Axis{n}" for n in node_ids]
    out = ['VERSION "omr-rt CANSimple 0.6.x subset"', "", "NS_ :", "", "BS_:", "",
           "BU_: Host " + " ".join(boards), ""]
    floats, values = [], []
    for n in node_ids:
        board = f"ODrive_Axis{n}"
        for cmd, name, length, sender, signals in FRAMES:
            fid = arbitration_id(n, cmd)
            tx, rx = (board, "Host") if sender == "board" else ("Host", board)
            out.append(f"BO_ {fid} Axis{n}_{name}: {length} {tx}")
            for sig, start, bits, kind, unit in signals:
                sign = "-" if kind == "f" else "+"
                lo, hi = ("-3.40282347E+038", "3.40282347E+038") if kind == "f" else ("0", str(2 ** bits - 1))
                out.append(f' SG_ {sig} : {start}|{bits}@1{sign} (1,0) [{lo}|{hi}] "{unit}" {rx}')
                if kind == "f":
                    floats.append(f"SIG_VALTYPE_ {fid} {sig} : 1;")
                if sig in CHOICES:
                    pairs = " ".join(f'{v} "{t}"' for v, t in CHOICES[sig].items())
                    values.append(f"VAL_ {fid} {sig} {pairs} ;")
            out.append("")
    out += floats + [""] + values + [""]
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m omr_rt.canbus.dbc", description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args(argv)
    sys.stdout.write(generate(args.nodes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
