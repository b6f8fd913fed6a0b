"""``omr-rt teleop`` driven as a person would: in a terminal under tmux, keys held and released,
the pane closed, while the daemon runs against firmware-sim in real time."""

import shutil
import subprocess
import sys
import time
import uuid

import pytest

from commandrig import CommandedRun
from daemonrig import ROOT

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed (make tools)")


class Terminal:
    """A tmux server of the test's own, one window running ``command``."""

    def __init__(self, command):
        self.server = f"omr-{uuid.uuid4().hex[:8]}"
        self.tmux("new-session", "-d", "-s", "t", "-x", "100", "-y", "20", command)

    def tmux(self, *args) -> str:
        return subprocess.run(["tmux", "-L", self.server, *args], capture_output=True, text=True, check=True).stdout

    def screen(self) -> str:
        return self.tmux("capture-pane", "-p", "-t", "t")

    def wait_for(self, text: str, timeout_s: float = 15.0) -> str:
        deadline = time.monotonic() + timeout_s
        while text not in (screen := self.screen()):
            assert time.monotonic() < deadline, screen
            time.sleep(0.1)
        return screen

    def hold(self, key: str, seconds: float, every_s: float = 0.05) -> None:
        """A held key, as a terminal's auto-repeat sends it."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.tmux("send-keys", "-t", "t", key)
            time.sleep(every_s)

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.server, "kill-server"], capture_output=True)


def teleop_command(socket_path) -> str:
    return f"{sys.executable} -m omr_rt.cli.main teleop --socket {socket_path} --speed 0.1"


# the deadman far longer than the stops asserted (1.5 s): only teleop's own stop can stop the robot in time
LONG_DEADMAN = "[commands]\ntimeout_s = 3.0\n"

def test_holding_a_key_moves_the_robot_and_releasing_it_stops_it(tmp_path, channel):
    with CommandedRun(tmp_path, channel, extra=LONG_DEADMAN) as run:
        terminal = Terminal(f"cd {ROOT} && {teleop_command(run.socket)}")
        try:
            terminal.wait_for("state HOLD")
            terminal.hold("w", 2.0)  # forward, body frame: +x at heading 0
            moving = run.client.status()
            screen = terminal.screen()
            released = time.monotonic()
            status = run.wait_for(lambda s: s["source"] == "hold" and max(abs(v) for v in s["velocity"]) < 0.02,
                                  3.0)
            stopped = time.monotonic()
        finally:
            terminal.close()
        assert moving["velocity"][0] > 0.08 and moving["source"] in ("velocity", "stop")
        assert "command vx +0.100" in screen and "state RUNNING" in screen  # what the person sees
        assert status["pose"][0] > 0.1 and abs(status["pose"][1]) < 0.02
        # the release (0.15 s after the last repeat), then the stop's deceleration from 0.1 m/s: about 0.5 s
        assert stopped - released < 1.5
        code, summary, err, _ = run.stop()
    assert code == 0, err


def test_closing_the_pane_stops_the_robot(tmp_path, channel):
    with CommandedRun(tmp_path, channel, extra=LONG_DEADMAN) as run:
        terminal = Terminal(f"cd {ROOT} && {teleop_command(run.socket)}")
        try:
            terminal.wait_for("state HOLD")
            terminal.hold("a", 1.0)  # left: +y
            assert run.client.status()["velocity"][1] > 0.05
            closed = time.monotonic()
            terminal.tmux("kill-pane", "-t", "t")  # SIGHUP to teleop while the key is still "held"
            run.wait_for(lambda s: s["source"] == "hold" and max(abs(v) for v in s["velocity"]) < 0.02, 3.0)
            stopped = time.monotonic()
        finally:
            terminal.close()
        assert stopped - closed < 1.5
        code, summary, err, _ = run.stop()
    assert code == 0, err


def test_a_joystick_drives_it(tmp_path, channel):
    """A Linux joystick device is a stream of js_event records (linux/joystick.h); a FIFO carries
    the same bytes, written here as a stick pushed forward and let go."""
    import os
    import struct

    device = tmp_path / "js0"
    os.mkfifo(device)
    with CommandedRun(tmp_path, channel, extra=LONG_DEADMAN) as run:
        terminal = Terminal(f"cd {ROOT} && {teleop_command(run.socket)} --joystick {device}")
        try:
            terminal.wait_for("state HOLD")
            with open(device, "wb", buffering=0) as stick:
                axis = lambda number, value: stick.write(struct.pack("<IhBB", 0, value, 0x02, number))  # noqa: E731
                axis(1, -32767)  # pushed forward: +x
                time.sleep(1.5)
                moving = run.client.status()
                axis(1, 0)  # let go
                released = time.monotonic()
                status = run.wait_for(lambda s: s["source"] == "hold" and max(abs(v) for v in s["velocity"]) < 0.02,
                                      3.0)
                stopped = time.monotonic()
        finally:
            terminal.close()
        assert moving["velocity"][0] > 0.08 and abs(moving["velocity"][1]) < 0.02
        assert status["pose"][0] > 0.05 and stopped - released < 1.5
        code, summary, err, _ = run.stop()
    assert code == 0, err
