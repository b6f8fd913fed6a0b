"""``omr-rt check-boards`` and the daemon's pre-flight against firmware-sim: every misconfiguration is
refused with the line that names it, and a daemon refuses to arm on one (exit 2, nothing armed)."""

import json
import subprocess
import sys

import pytest

from omr_rt.canbus import cansimple as cs

from daemonrig import ROOT, events, finish, frames, start_daemon, write_config
from simhost import ProcessSim

ENDPOINTS = ROOT / "tests" / "fixtures" / "flat_endpoints-firmware-sim.json"
WITH_ENDPOINTS = f'[boards]\nendpoints_json = "{ENDPOINTS}"\n'


def check_boards(channel, config, *args):
    return subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "check-boards", "--interface", "localcan",
                           "--channel", channel, "--config", str(config), "--window", "0.5", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


MISCONFIGURED = [
    # fault(s), the failing line begins with, and says
    ("encoder-off:node=1", "node 1: encoder period: no estimates", "encoder_msg_rate_ms = 1"),
    ("encoder-slow:node=1,ms=10", "node 1: encoder period: ", "loss monitor would count"),
    ("watchdog-off:node=2", "node 2: watchdog: off", "enable_watchdog = True"),
    ("vel-limiter:node=0", "node 0: torque-mode velocity limiter: on", "fights tau_BV"),
    ("old-firmware:node=0,version=0.5.6", "node 0: firmware: 0.5.6", "0.6 or newer"),
    ("spoof:node=1", "node 1: present: 2 answers to 1 Get_Version request(s)", "two boards answer this node id"),
]


@pytest.mark.parametrize("fault, begins, says", MISCONFIGURED, ids=[m[0].split(":")[0] for m in MISCONFIGURED])
def test_each_misconfiguration_is_refused_with_its_line(tmp_path, channel, fault, begins, says):
    config = write_config(tmp_path, WITH_ENDPOINTS)
    sim = ProcessSim(channel, config, extra=["--fault", fault])
    try:
        result = check_boards(channel, config)
    finally:
        sim.stop()
    assert result.returncode == 2, result.stdout + result.stderr
    error = result.stderr.strip().splitlines()[-1]
    assert error.startswith(f"omr-rt: error: {begins}") and says in error, error
    assert "REFUSE" in result.stdout and says in result.stdout  # the table says it too


def test_well_set_boards_pass_and_the_table_is_json_for_programs(tmp_path, channel):
    config = write_config(tmp_path, WITH_ENDPOINTS)
    sim = ProcessSim(channel, config)
    try:
        result = check_boards(channel, config, "--json")
    finally:
        sim.stop()
    assert result.returncode == 0, result.stderr
    lines = json.loads(result.stdout)
    assert {line["verdict"] for line in lines} <= {"ok", "info", "warn"}
    by = {(line["node"], line["check"]): line for line in lines}
    for node in (0, 1, 2):
        assert by[(node, "firmware")]["value"] == "0.6.10, hardware 5.2.0"
        # read by RxSdo: the tests' tolerant simulated watchdog (0.5 s) against [boards] watchdog_timeout_s 0.1
        assert (by[(node, "watchdog")]["value"], by[(node, "watchdog")]["verdict"]) == ("on, timeout 0.5 s", "warn")
        assert by[(node, "torque-mode velocity limiter")]["verdict"] == "ok"
        assert by[(node, "bus voltage")]["value"] == "24.0 V"
        assert by[(node, "heartbeat period")]["verdict"] == "ok"
        period = float(by[(node, "encoder period")]["value"].split(" ms")[0])
        assert 0.9 <= period <= 1.6, period  # 1 ms, and a loaded host's simulator skips ticks
    assert by[(None, "bus load")]["verdict"] in ("ok", "warn")


def test_a_wrong_node_id_is_named_both_ways(tmp_path, channel):
    sim_config = write_config(tmp_path, name="sim.toml")
    host = write_config(tmp_path, "[can]\nnode_ids = [0, 1, 3]\n", name="host.toml")
    sim = ProcessSim(channel, sim_config)
    try:
        result = check_boards(channel, host)
    finally:
        sim.stop()
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith("omr-rt: error: node 3: present: no answer")
    assert "not configured" in result.stdout and "2     not configured" in result.stdout


def test_the_daemon_refuses_to_arm_and_arms_nothing(tmp_path, channel):
    config = write_config(tmp_path, WITH_ENDPOINTS + 'preflight = "refuse"\n')  # the default (the rig warns)
    log = tmp_path / "refused.mcap"
    sim = ProcessSim(channel, config, extra=["--fault", "watchdog-off:node=2"])
    code, summary, err = finish(start_daemon(channel, config, "--duration", 5, log=log))
    sim_summary = sim.stop()
    assert code == 2 and summary["state"] == "REFUSED"
    assert err.strip().splitlines()[-1].startswith("omr-rt: error: refused: pre-flight: node 2: watchdog: off")
    assert sim_summary["axis_states"] == {"0": 1, "1": 1, "2": 1} and sim_summary["torque_commands"] == 0
    states = [struct_u32(data) for _, _, cmd, data in frames(log, "/can/tx") if cmd == cs.SetAxisState.CMD]
    assert cs.AxisState.CLOSED_LOOP_CONTROL not in states
    assert any(e[2] == "preflight-refuse" and "node 2: watchdog: off" in e[3] for e in events(log))


def test_preflight_warn_arms_with_a_warning(tmp_path, channel):
    config = write_config(tmp_path, WITH_ENDPOINTS + 'preflight = "warn"\n')
    sim = ProcessSim(channel, config, extra=["--fault", "watchdog-off:node=2"])
    code, summary, err = finish(start_daemon(channel, config, "--duration", 1.0))
    sim.stop()
    assert code == 0, err
    assert any(w.startswith("pre-flight: node 2: watchdog: off") for w in summary["warnings"])
    assert summary["ticks"] >= 900


def test_the_last_fault_is_read_before_arming_clears_it(tmp_path, channel):
    """The board comes up with a watchdog trip latched: the log names it before the arming that clears it."""
    config = write_config(tmp_path)
    log = tmp_path / "evidence.mcap"
    sim = ProcessSim(channel, config, extra=["--fault", f"axis-error:node=1,at=0,code={cs.AxisError.WATCHDOG_TIMER_EXPIRED}"])
    code, summary, err = finish(start_daemon(channel, config, "--duration", 1.0, log=log))
    sim.stop()
    assert code == 0, err
    names = [(e[2], e[3]) for e in events(log)]
    evidence = next(k for k, (name, text) in enumerate(names)
                    if name == "preflight-warn" and text.startswith("node 1: errors: active WATCHDOG_TIMER_EXPIRED, "
                                                                    "disarm reason WATCHDOG_TIMER_EXPIRED"))
    assert evidence < names.index(("arming", ""))
    rx = [data for _, node, cmd, data in frames(log, "/can/rx") if node == 1 and cmd == cs.ErrorStatus.CMD]
    assert cs.ErrorStatus.decode(rx[0]) == cs.ErrorStatus(cs.AxisError.WATCHDOG_TIMER_EXPIRED,
                                                          cs.AxisError.WATCHDOG_TIMER_EXPIRED)


def struct_u32(data: bytes) -> int:
    return int.from_bytes(data[:4], "little")
