"""``omr-rt check-wheels`` in a terminal under tmux, as a person would run it, against firmware-sim with a
swapped pair of nodes and a motor mounted the other way round; the lines it prints make the robot run as
a correctly wired one."""

import os
import re
import shutil
import sys

import pytest

from daemonrig import ROOT, finish, start_daemon, write_config
from simhost import ProcessSim
from terminal import Terminal

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed (make tools)")

MISWIRED = """
[firmware_sim]
wheel_nodes = [0, 2, 1]          # wheels 2 and 3 have each other's boards
motor_directions = [1, 1, -1]    # wheel 3's motor is mounted the other way round
"""
LIFTED = MISWIRED + """
wheels_in_air = true
[plant]
viscous_friction_nm_s_per_rad = [0.01, 0.01, 0.01]   # a lifted wheel spins up to torque / friction
"""


def test_check_wheels_finds_the_swap_and_the_reversed_motor_and_its_lines_fix_the_robot(tmp_path, channel):
    robot = write_config(tmp_path, name="robot.toml")
    sim = ProcessSim(channel, write_config(tmp_path, LIFTED, name="lifted.toml"), hand=True)
    command = (f"cd {ROOT} && env OMR_LOCALCAN_DIR={os.environ['OMR_LOCALCAN_DIR']} {sys.executable} -m omr_rt.cli.main "
               f"check-wheels --config {robot} --interface localcan --channel {channel} --spin; sleep 60")
    terminal = Terminal(command)
    try:
        for wheel, (node, moved) in enumerate([(0, "+0.250"), (2, "+0.250"), (1, "-0.250")], start=1):
            terminal.wait_for(f"Wheel {wheel} (it pushes towards")
            sim.turn(wheel, 0.25)  # the person's hand: a quarter turn the way the wheel pushes
            terminal.wait_for(f"wheel {wheel}: node {node} moved {moved} rev at the motor")
        screen = terminal.wait_for("[y/N]")
        assert "backward: its motor is mounted the other way round" in screen
        assert "the wheels say otherwise" in screen
        node_ids = re.search(r"node_ids = \[[0-9, ]+\]", screen.split("the wheels say otherwise")[1]).group(0)
        directions = re.search(r"wheel_directions = \[[-0-9, ]+\]", screen.split("the wheels say otherwise")[1]).group(0)
        assert (node_ids, directions) == ("node_ids = [0, 2, 1]", "wheel_directions = [1, 1, -1]")
        terminal.type("y")  # spin each wheel, as a second check
        screen = terminal.wait_for("spun each wheel; every board IDLE again", 30.0)
    finally:
        terminal.close()
        sim_summary = sim.stop()
    spun = re.findall(r"wheel (\d) \(node (\d)\): its motor turned ([-+][0-9.]+) rev: as commanded", screen)
    assert [(w, n) for w, n, _ in spun] == [("1", "0"), ("2", "2"), ("3", "1")]
    assert [float(r) > 0.1 for _, _, r in spun] == [True, True, False] and float(spun[2][2]) < -0.1
    assert sim_summary["axis_states"] == {"0": 1, "1": 1, "2": 1}  # every board IDLE again

    # the lines as printed, in the robot's config: the miswired robot on the floor runs as a right one
    fixed = write_config(tmp_path, f"[can]\n{node_ids}\n{directions}\n", name="fixed.toml")
    right = run_lockstep(tmp_path, channel + "r", write_config(tmp_path, name="right.toml"), robot)
    miswired = run_lockstep(tmp_path, channel + "m", write_config(tmp_path, MISWIRED, name="miswired.toml"), fixed)
    unfixed = run_lockstep(tmp_path, channel + "u", write_config(tmp_path, MISWIRED, name="miswired.toml"), robot)
    for key in ("max_abs_velocity", "final_position_error", "max_abs_torque"):
        assert miswired[key] == pytest.approx(right[key], abs=1e-9), key
    # without them the estimate is wrong and the controller diverges (or the daemon stops on it)
    assert unfixed["exit_code"] != 0 or max(unfixed["final_position_error"]) > 100 * max(right["final_position_error"])


def run_lockstep(tmp_path, channel, sim_config, host_config) -> dict:
    sim = ProcessSim(channel, sim_config, lockstep=True)
    code, summary, err = finish(start_daemon(channel, host_config, "--lockstep", "--duration", 4))
    sim.stop()
    assert summary is not None, err
    return summary


def test_the_bringup_config_holds_a_lifted_robot(tmp_path, channel):
    """config/bringup.toml against firmware-sim with the wheels in the air (lockstep, the constant reference):
    it arms, holds the start pose within its low bounds and torque limit, and stops cleanly."""
    import tomllib

    import tomli_w

    data = tomllib.loads((ROOT / "config" / "bringup.toml").read_text())
    data["can"].update(interface="localcan", channel=channel)
    data["commands"] = {"socket": str(tmp_path / "bringup.sock")}
    data["firmware_sim"] = {"wheels_in_air": True}
    data["plant"] = {"viscous_friction_nm_s_per_rad": [0.002, 0.002, 0.002]}
    config = tmp_path / "bringup.toml"
    config.write_text(tomli_w.dumps(data))
    sim = ProcessSim(channel, config, lockstep=True)
    code, summary, err = finish(start_daemon(channel, config, "--lockstep", "--trajectory", "constant",
                                             "--duration", 3))
    sim.stop()
    assert code == 0, err
    assert summary["ticks"] >= 2990 and summary["max_bound_violation"] == [0.0, 0.0, 0.0]
    assert max(summary["max_abs_torque"]) <= 0.3 and max(summary["final_position_error"]) < 1e-3
