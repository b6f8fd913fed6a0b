"""Telemetry over CAN: each telemetry fault of firmware-sim is a warning first, then the controlled stop,
before the board reaches its own limit; the log's /omr/boards channel and replay's report of it."""

import json
import os
import socket
import subprocess
import sys

import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt.logs.reader import McapLog

from daemonrig import ROOT, events, finish, frames, start_daemon, write_config
from simhost import ProcessSim

# the daisy's wheel torques after its first second are 0.05-0.1 N m: shortfall levels of that size
SAFETY = """
[safety]
torque_shortfall_warn_nm = 0.02
torque_shortfall_stop_nm = 0.03
"""

FAULTS = [
    # fault, what the warning and the stop name. Each starts once BV has caught up with the daisy (after 3 s:
    # before, a stop of the reference leaves the robot its catching up to do, seconds of it), and the board's
    # own trip comes 1.5 s or more after the stop level
    ("undervoltage:at=4.5,rate=4", "bus voltage"),  # 20 V (warning) at 5.5 s, 18 V (stop) at 6 s, 12 V (trip) at 7.5 s
    ("overtemp:node=1,at=4,rate=20", "motor temperature"),  # 80 at 6.75 s, 100 at 7.75 s, 120 (trip) at 8.75 s
    # a motor grown weak once the daisy is tracked (its torques 0.05-0.1 N m): no trip, it cannot follow
    ("torque-limit:node=2,at=4,limit=0.06", "the motor delivers"),
]


@pytest.mark.parametrize("fault, names", FAULTS, ids=[f[0].split(":")[0] for f in FAULTS])
def test_a_warning_then_the_controlled_stop_before_the_board_trips(tmp_path, channel, fault, names):
    config = write_config(tmp_path, SAFETY)
    log = tmp_path / "telemetry.mcap"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)  # systemd's end of sd_notify
    notify.bind(str(tmp_path / "notify"))
    sim = ProcessSim(channel, config, extra=["--fault", fault])
    code, summary, err = finish(start_daemon(channel, config, "--duration", 12, log=log,
                                             env=dict(os.environ, NOTIFY_SOCKET=str(tmp_path / "notify"))))
    sim.stop()
    notify.setblocking(False)
    statuses = []
    while True:
        try:
            statuses += [line for line in notify.recv(4096).decode().splitlines() if line.startswith("STATUS=")]
        except BlockingIOError:
            break
    notify.close()
    assert code == 3, err
    assert summary["state"] == "FAULT" and summary["exit_reason"].startswith("stopped: node ") and \
        names in summary["exit_reason"]
    assert summary["stop"]["kind"] == "controlled" and summary["stop"]["duration_s"] > 0  # decelerated to rest
    seen = [(t, name, text) for t, _, name, text in events(log)]  # in the order the daemon logged them
    warning = next(k for k, (_, name, text) in enumerate(seen) if name == "board-warning" and names in text)
    stop = next(k for k, (_, name, text) in enumerate(seen) if name == "board-stop" and names in text)
    end = next(k for k, (_, name, text) in enumerate(seen) if name == "stopped" and text.startswith("controlled stop"))
    assert warning < stop < end
    stopped = seen[end][0]
    said = [k for k, line in enumerate(statuses) if names in line]
    assert statuses[said[0]].startswith("STATUS=WARNING: node ")  # what systemctl status shows, in order
    assert any(statuses[k].startswith("STATUS=STOPPING: node ") for k in said[1:])
    # no board reported an error (its own trip) while the daemon controlled: it stopped first
    tripped = [t for t, node, cmd, data in frames(log, "/can/rx")
               if cmd == cs.Heartbeat.CMD and cs.Heartbeat.decode(data).axis_error and t <= stopped]
    assert not tripped
    assert summary["ticks"] > 1000


def test_the_boards_channel_and_replays_report(tmp_path, channel):
    config = write_config(tmp_path)
    log = tmp_path / "boards.mcap"
    sim = ProcessSim(channel, config, extra=["--fault", "undervoltage:at=0,rate=1,to=21"])
    code, summary, err = finish(start_daemon(channel, config, "--duration", 3, log=log))
    sim_summary = sim.stop()
    assert code == 0, err
    records = [m for _, _, m in McapLog(log).messages(topics=["/omr/boards"])]
    by_node = {n: [m for m in records if m["node"] == n] for n in (0, 1, 2)}
    duration = records[-1]["t"] - records[0]["t"]
    for node, rows in by_node.items():
        assert len(rows) >= 0.8 * 10 * duration, (node, len(rows))  # 10 Hz per board
        last = rows[-1]
        assert set(last) >= {"bus_voltage_v", "bus_current_a", "fet_temperature_c", "motor_temperature_c",
                             "iq_setpoint_a", "iq_measured_a", "torque_target_nm", "torque_estimate_nm",
                             "electrical_power_w", "mechanical_power_w", "active_errors", "disarm_reason", "errors"}
        assert last["errors"] == "NONE" and last["active_errors"] == 0
        # (each field is its message's last answer, asked for at its own moment: Iq = torque / Kt is
        # checked where the values are of one instant, tests/test_boards.py)
    volts = [m["bus_voltage_v"] for m in by_node[0] if m["bus_voltage_v"] is not None]
    assert volts[0] > volts[-1] >= 21.0 - 0.5  # the supply sags 1 V/s to 21 V (less the source resistance's drop)
    report = json.loads(subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "replay", str(log), "--json"],
                                       cwd=ROOT, capture_output=True, text=True, check=True).stdout)["boards"]
    assert report["min_bus_voltage_v"] == pytest.approx(min(m["bus_voltage_v"] for m in records
                                                            if m["bus_voltage_v"] is not None))
    assert report["peak_bus_current_a"] > 0 and report["peak_motor_temperature_c"] >= 25.0
    energy = 0.0  # the trapezoid of each board's V x I between its records
    for rows in by_node.values():
        power = [(m["t"], m["bus_voltage_v"] * m["bus_current_a"]) for m in rows if m["bus_current_a"] is not None]
        energy += sum((t1 - t0) * (p0 + p1) / 2 for (t0, p0), (t1, p1) in zip(power, power[1:]))
    assert report["energy_j"] == pytest.approx(energy, abs=1e-5)
    text = subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "replay", str(log)], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout
    assert f"boards: bus voltage min {report['min_bus_voltage_v']:.1f} V" in text
