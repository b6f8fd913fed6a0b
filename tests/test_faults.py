"""The robustness matrix: one fault at a time, injected by the simulator, against the daemon.

The README's fault table says the same; keep them together.
"""

import struct

import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt.logs.reader import McapLog

from daemonrig import events, finish, frames, start_daemon, write_config
from simhost import ProcessSim

AGE = 0.1  # [daemon] max_encoder_age_s in these runs
LIMITS = f"[daemon]\nmax_encoder_age_s = {AGE}\nheartbeat_timeout_s = 0.5\n"


def run_with(tmp_path, channel, faults, duration=4.0):
    cfg = write_config(tmp_path, LIMITS)
    log = tmp_path / "fault.mcap"
    extra = [arg for spec in faults for arg in ("--fault", spec)]
    sim = ProcessSim(channel, cfg, extra=extra)
    code, summary, err = finish(start_daemon(channel, cfg, "--duration", duration, log=log))
    sim_summary = sim.stop()
    return code, summary, sim_summary, log, err


def fault_delay(log, node):
    """Seconds from the node's last encoder frame on the bus to the daemon's fault event."""
    last = max(t for t, n, cmd, _ in frames(log, "/can/rx") if n == node and cmd == cs.EncoderEstimates.CMD)
    fault = [t for t, level, _, _ in events(log) if level == "fault"][0]
    return (fault - last) / 1e9


def stopped_safely(log):
    """The last commands: zero torque on every axis, then IDLE."""
    tx = [f for f in frames(log, "/can/tx") if f[2] in (cs.SetInputTorque.CMD, cs.SetAxisState.CMD)]
    return ([struct.unpack_from("<f", f[3])[0] for f in tx[-6:-3]] == [0.0] * 3
            and [struct.unpack("<I", f[3])[0] for f in tx[-3:]] == [cs.AxisState.IDLE] * 3)


RIDE_THROUGH = [
    # spec, what the summary must show
    ("drop:rate=0.1,seed=3", lambda s, sim: s["stale_ticks"] > 100 and sim["fault_actions"]["drop"] > 500),
    ("delay:ms=5,jitter=3,seed=2", lambda s, sim: sim["fault_actions"]["delay"] > 5000),
    ("corrupt:mode=nan,rate=0.2,at=1", lambda s, sim: s["frames"]["invalid"] > 500),
    ("corrupt:mode=length,rate=0.2,at=1", lambda s, sim: s["frames"]["invalid"] > 500),
    ("corrupt:mode=flip,rate=0.005,at=1,seed=4",
     lambda s, sim: s["frames"]["invalid"] + s["frames"]["inconsistent"] > 0),
    ("babble:rate=2000,at=1,for=1,seed=5", lambda s, sim: s["frames"]["foreign"] + s["frames"]["invalid"] > 1500),
]


@pytest.mark.parametrize("spec, check", RIDE_THROUGH, ids=[r[0].split(":")[0] + "-" + r[0].split(",")[0].split("=")[-1]
                                                           for r in RIDE_THROUGH])
def test_rides_through(tmp_path, channel, spec, check):
    code, summary, sim, log, err = run_with(tmp_path, channel, [spec])
    assert code == 0, summary and summary["exit_reason"] or err
    assert summary["exit_reason"] == "stopped: reference finished"
    assert check(summary, sim), (summary["frames"], summary["stale_ticks"], sim["fault_actions"])
    assert max(summary["final_position_error"]) < 0.02  # still tracking


SAFE_STOP = [
    # spec, node, reason, must the fault come within the data-age limit + 1 tick?
    ("drop:node=1,at=3.0", 1, "encoder data of node 1", True),
    ("delay:ms=150,at=3.0", None, "encoder data of node", True),
    ("stall:node=2,at=3.0", 2, "encoder data of node 2", True),
    ("reboot:node=0,at=3.0,for=0.3", 0, "encoder data of node 0", True),
    ("axis-error:node=1,at=3.0", 1, "node 1 reports axis error DC_BUS_UNDER_VOLTAGE (0x00000200)", False),
    ("spoof:node=1,at=3.0", 1, "inconsistent encoder data on node 1", False),
    ("drop:rate=0.7,at=3.0,seed=6", None, "encoder loss", False),
]


@pytest.mark.parametrize("spec, node, reason, timed", SAFE_STOP, ids=[s[0].split(",")[0] for s in SAFE_STOP])
def test_stops_safely(tmp_path, channel, spec, node, reason, timed):
    code, summary, sim, log, err = run_with(tmp_path, channel, [spec], duration=8.0)
    assert code == 3, err
    assert reason in summary["exit_reason"] and summary["state"] == "FAULT"
    assert stopped_safely(log)
    faults = [e for e in events(log) if e[1] == "fault"]
    assert len(faults) == 1 and reason in faults[0][3]  # the log names the fault and the node
    assert summary["ticks"] > 500  # it controlled for a while before the fault (3 s after the simulator started)
    if timed:
        # the data-age limit plus one tick, plus 15 ms of slack for the shared VM's stalls
        assert fault_delay(log, node if node is not None else 0) <= AGE + 0.001 + 0.015


def test_spoof_is_reported_not_mixed(tmp_path, channel):
    """Until the fault, the daemon used only estimates that fit the node's motion."""
    code, summary, sim, log, err = run_with(tmp_path, channel, ["spoof:node=1,at=3.0,offset=0.3"], duration=8.0)
    assert code == 3 and summary["frames"]["inconsistent"] > 20
    states = [m for _, _, m in McapLog(log).messages(topics=["/omr/state"])]
    speeds = [abs(v) for m in states for v in m["qdot"]]
    assert max(speeds) < 0.4  # a mixed-in 0.3 rev offset would have made the velocity jump
