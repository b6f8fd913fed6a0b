"""``omr-rt setup-boards`` against firmware-sim: nothing is written without a yes; what it writes (and saves,
over the boards' reboot) is what check-boards then reads back."""

import json
import subprocess
import sys

from daemonrig import ROOT, write_config
from simhost import ProcessSim
from test_check_boards import WITH_ENDPOINTS, check_boards

MISCONFIGURED = ["--fault", "watchdog-off:node=2", "--fault", "encoder-slow:node=1", "--fault", "vel-limiter:node=0"]


def setup_boards(channel, config, answer=None, *args):
    return subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "setup-boards", "--interface", "localcan",
                           "--channel", channel, "--config", str(config), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, input=answer)


def refused(result) -> list[str]:
    return sorted((line["node"], line["check"]) for line in json.loads(result.stdout) if line["verdict"] == "refuse")


def test_setup_boards_asks_writes_saves_and_check_boards_reads_it_back(tmp_path, channel):
    config = write_config(tmp_path, WITH_ENDPOINTS)
    sim = ProcessSim(channel, config, extra=MISCONFIGURED)
    try:
        before = check_boards(channel, config, "--json")
        assert before.returncode == 2
        wrong = [(0, "torque-mode velocity limiter"), (1, "encoder estimates rate"), (1, "encoder period"),
                 (2, "watchdog")]
        assert refused(before) == wrong

        declined = setup_boards(channel, config, "n\n")
        assert declined.returncode == 1 and "nothing written" in declined.stdout, declined.stderr
        shown = declined.stdout
        assert "axis0.config.enable_watchdog" in shown and "False -> True" in shown  # node 2's
        assert "axis0.config.can.encoder_msg_rate_ms" in shown and "10 -> 1" in shown  # node 1's
        assert "axis0.controller.config.enable_torque_mode_vel_limit" in shown
        assert refused(check_boards(channel, config, "--json")) == wrong  # nothing changed

        done = setup_boards(channel, config, "y\n")
        assert done.returncode == 0, done.stdout + done.stderr
        assert "saved and rebooted node(s) 0, 1, 2" in done.stdout

        after = check_boards(channel, config, "--json")
        assert after.returncode == 0, after.stdout
        lines = {(line["node"], line["check"]): line for line in json.loads(after.stdout)}
        for node in (0, 1, 2):  # as [boards] says: the watchdog at 0.1 s (the simulated ones were at 0.5 s)
            assert (lines[(node, "watchdog")]["value"], lines[(node, "watchdog")]["verdict"]) == \
                ("on, timeout 0.1 s", "ok")
            assert lines[(node, "torque-mode velocity limiter")]["value"].startswith("off")
            assert lines[(node, "encoder estimates rate")]["value"] == "1 ms"

        again = setup_boards(channel, config, None, "--yes")
        assert again.returncode == 0 and "every setting is as" in again.stdout
    finally:
        summary = sim.stop()
    # node 0: limiter, watchdog timeout; node 1: encoder rate, watchdog timeout; node 2: watchdog, its timeout
    assert summary["sdo_writes"] == 6
