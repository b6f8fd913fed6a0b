"""The daemon against the simulator over localcan, as two processes."""

import os
import signal
import struct
import time

import can
import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt import config as config_mod
from omr_rt.logs.reader import McapLog
from omr_rt.metrics.summary import summarize
from omr_rt.analysis.simulator import setup_from, simulate

from daemonrig import events, finish, frames, start_daemon, write_config
from simhost import ProcessSim

TORQUE, STATE = cs.SetInputTorque.CMD, cs.SetAxisState.CMD


def torque_of(data):
    return struct.unpack_from("<f", data)[0]


def test_lockstep_matches_the_offline_simulator(tmp_path, channel):
    cfg_path = write_config(tmp_path)
    log = tmp_path / "lockstep.mcap"
    sim = ProcessSim(channel, cfg_path, lockstep=True)
    code, summary, err = finish(start_daemon(channel, cfg_path, "--lockstep", "--duration", 6, log=log))
    sim_summary = sim.stop()
    assert code == 0, err
    assert summary["exit_reason"] == "stopped: reference finished"
    # 6 s of the daisy, then the controlled stop: the reference decelerates to rest from 6.0 s
    assert summary["stop"]["kind"] == "controlled" and summary["stop"]["unsent"] == []
    states = [m["t"] for _, _, m in McapLog(log).messages(topics=["/omr/state"])]
    assert sum(t < 6.0 - 1e-9 for t in states) == 6000 and len(states) == summary["ticks"]
    assert 0 < summary["stop"]["duration_s"] == pytest.approx(states[-1] - 6.0, abs=1e-6)
    offline = summarize(simulate(config_mod.load_file(cfg_path),
                                 setup_from(config_mod.load_file(cfg_path), "bv", duration=6.0 - 0.001)))
    # the same qualitative results; float32 on the wire makes the numbers differ a little
    for key in ("max_abs_velocity", "max_bound_violation", "max_abs_torque"):
        assert summary[key] == pytest.approx(offline[key], abs=2e-3), key
    assert summary["time_inside_bounds_s"] == pytest.approx(offline["time_inside_bounds_s"], abs=0.005)
    assert summary["time_to_converge_s"] == pytest.approx(offline["time_to_converge_s"], abs=0.02)
    assert max(summary["max_bound_violation"]) < 0.03 * 0.3
    # a tick count that matches the frames: 3 torque commands per tick, then 3 zeros to stop
    tx = frames(log, "/can/tx")
    torque = [f for f in tx if f[2] == TORQUE]
    assert summary["frames"]["torque_commands"] == 3 * summary["ticks"]
    assert len(torque) == 3 * summary["ticks"] + 3
    assert sim_summary["torque_commands"] == len(torque)
    assert [torque_of(f[3]) for f in torque[-3:]] == [0.0, 0.0, 0.0]


def test_realtime_ten_seconds_tracks_without_fault(tmp_path, channel):
    cfg_path = write_config(tmp_path)
    sim = ProcessSim(channel, cfg_path)
    code, summary, err = finish(start_daemon(channel, cfg_path, "--duration", 10, log=tmp_path / "rt.mcap"))
    sim_summary = sim.stop()
    assert code == 0, err
    assert summary["state"] == "FINISHED"
    assert summary["ticks"] + summary["skipped_ticks"] >= 9990
    # it converges (BV takes 2.86 s offline) and stays on the reference. A stall of this shared VM
    # (tens of ms with a stale torque; four of 34-51 ms within 0.15 s were seen) pushes the error
    # past 0.01 for a while, so the second of the stall is left out of the tolerance check, and the
    # whole run after 3.5 s is held to a looser bound
    assert summary["time_to_converge_s"] is not None
    log = tmp_path / "rt.mcap"
    stalls = [m["tick"] * 0.001 for _, _, m in McapLog(log).messages(topics=["/omr/timing"])
              if m["wake_latency_us"] > 20e3]
    errors = [(m["t"], max(abs(a - b) for a, b in zip(m["q"], m["q_d"])))
              for _, _, m in McapLog(log).messages(topics=["/omr/state"]) if m["t"] >= 3.5]
    assert len(errors) > 6000 and max(e for _, e in errors) < 0.05, (stalls, max(e for _, e in errors))
    calm = [e for t, e in errors if not any(s <= t <= s + 1.0 for s in stalls)]
    assert len(calm) > 3000 and sum(e < 0.01 for e in calm) >= 0.99 * len(calm), (stalls, max(calm))
    assert max(summary["final_position_error"]) < 0.01
    # real time on a shared 2-core machine: a stall of tens of ms during the initial
    # acceleration holds a stale torque, so the overshoot is looser than lockstep's 3 %
    assert max(summary["max_bound_violation"]) < 0.15 * 0.3
    frames_ = summary["frames"]
    assert frames_["tx"] >= 3 * summary["ticks"] and frames_["rx"] >= 2.9 * summary["ticks"]
    assert frames_["invalid"] == 0 and frames_["dropped"] == 0
    assert sim_summary["watchdog_trips"] == 0


def test_simulator_death_brings_fault_within_the_data_age_limit(tmp_path, channel):
    cfg_path = write_config(tmp_path, "[daemon]\nmax_encoder_age_s = 0.05\n")
    log = tmp_path / "fault.mcap"
    sim = ProcessSim(channel, cfg_path)
    daemon = start_daemon(channel, cfg_path, "--duration", 20, log=log)
    time.sleep(4.0)
    sim.proc.send_signal(signal.SIGKILL)
    sim.proc.communicate()
    code, summary, err = finish(daemon)
    assert code == 3, err
    assert "encoder data of node" in summary["exit_reason"]
    rx = frames(log, "/can/rx")
    last_encoder = max(t for t, node, cmd, _ in rx if cmd == cs.EncoderEstimates.CMD)
    fault = [t for t, level, name, _ in events(log) if level == "fault"][0]
    limit = config_mod.load_file(cfg_path).daemon.max_encoder_age_s
    # the data-age limit plus one tick, plus 15 ms of slack: this shared VM stalls processes 30-60 ms
    # now and then; measured without a stall it is the limit + about 1 ms
    assert (fault - last_encoder) / 1e9 <= limit + 0.001 + 0.015
    tx = frames(log, "/can/tx")
    after = [f for f in tx if f[0] >= last_encoder]
    stops = [f for f in after if f[2] in (TORQUE, STATE)][-6:]
    assert [torque_of(f[3]) for f in stops[:3]] == [0.0, 0.0, 0.0]
    assert all(f[2] == STATE and struct.unpack("<I", f[3])[0] == cs.AxisState.IDLE for f in stops[3:])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_cleanly(tmp_path, channel, sig):
    cfg_path = write_config(tmp_path)
    log = tmp_path / "term.mcap"
    sim = ProcessSim(channel, cfg_path)
    daemon = start_daemon(channel, cfg_path, "--duration", 30, log=log)
    time.sleep(3.0)
    assert daemon.poll() is None, daemon.communicate()
    daemon.send_signal(sig)
    code, summary, err = finish(daemon)
    sim.stop()
    assert code == 0, err
    assert summary["exit_reason"] == f"stopped: {sig.name}"
    tx = [f for f in frames(log, "/can/tx") if f[2] in (TORQUE, STATE)]
    assert [torque_of(f[3]) for f in tx[-6:-3]] == [0.0, 0.0, 0.0]
    assert [struct.unpack("<I", f[3])[0] for f in tx[-3:]] == [cs.AxisState.IDLE] * 3
    reader = McapLog(log)
    n = sum(1 for _ in reader.messages())
    assert reader.finished and n > 0


def test_sigkill_leaves_a_readable_log(tmp_path, channel):
    """SIGKILL of the daemon and its logger together: the file ends at the last closed chunk."""
    cfg_path = write_config(tmp_path)
    log = tmp_path / "kill.mcap"
    sim = ProcessSim(channel, cfg_path)
    daemon = start_daemon(channel, cfg_path, "--duration", 30, log=log, start_new_session=True)
    time.sleep(4.5)
    assert daemon.poll() is None, daemon.communicate()
    killed_at = time.time()
    os.killpg(daemon.pid, signal.SIGKILL)
    daemon.communicate()
    sim.stop()
    reader = McapLog(log)
    stamps = [ns for _, ns, _ in reader.messages(topics=["/omr/state"])]
    assert not reader.finished
    assert stamps, reader.status()
    assert killed_at - stamps[-1] / 1e9 <= 1.0 + 0.3  # at most a chunk (1 s) and its compression lost


def test_daemon_killed_alone_its_logger_finishes_the_file(tmp_path, channel):
    cfg_path = write_config(tmp_path)
    log = tmp_path / "kill1.mcap"
    sim = ProcessSim(channel, cfg_path)
    daemon = start_daemon(channel, cfg_path, "--duration", 30, log=log)
    time.sleep(3.0)
    assert daemon.poll() is None, daemon.communicate()
    daemon.send_signal(signal.SIGKILL)
    daemon.communicate()
    sim.stop()
    for _ in range(50):  # the logger finishes after the socket closes
        reader = McapLog(log)
        count = sum(1 for _ in reader.messages())
        if reader.finished:
            break
        time.sleep(0.1)
    assert reader.finished and count > 1000


@pytest.mark.parametrize("extra, message", [
    ("[daemon]\nrate_hz = 0.0\n", "rate_hz must be in"),
    ("[controller]\nupper_bounds = [0.19, 0.25, 0.3]\n", "condition (14)"),
    ("[daemon]\nunknown = 1\n", "unknown key 'unknown'"),
])
def test_invalid_config_is_refused_before_any_frame(tmp_path, channel, extra, message):
    cfg_path = write_config(tmp_path, extra, base=False)
    with can.Bus(interface="localcan", channel=channel) as sniffer:
        code, summary, err = finish(start_daemon(channel, cfg_path, "--duration", 1))
        assert code == 2 and summary is None
        assert message in err and err.count("\n") == 1
        assert sniffer.recv(0.3) is None


def test_no_boards_is_a_clear_fault(tmp_path, channel):
    cfg_path = write_config(tmp_path, "[daemon]\nstartup_timeout_s = 0.5\n")
    start = time.monotonic()
    code, summary, err = finish(start_daemon(channel, cfg_path, "--duration", 1, log=tmp_path / "none.mcap"))
    assert code == 3 and time.monotonic() - start < 10
    assert summary["exit_reason"] == "fault: no heartbeat from node(s) [0, 1, 2] within 0.5 s"
    assert summary["ticks"] == 0


def test_log_rotation_by_size(tmp_path, channel):
    cfg_path = write_config(tmp_path, "[logging]\nrotate_bytes = 300000\nchunk_interval_s = 0.05\n")
    log = tmp_path / "rot.mcap"
    sim = ProcessSim(channel, cfg_path, lockstep=True)
    code, summary, err = finish(start_daemon(channel, cfg_path, "--lockstep", "--duration", 3, log=log))
    sim.stop()
    assert code == 0, err
    files = [log] + sorted(tmp_path.glob("rot-*.mcap"))
    assert len(files) >= 3
    assert [f.name for f in files[1:3]] == ["rot-001.mcap", "rot-002.mcap"]
    states = 0
    for f in files:
        reader = McapLog(f)
        states += sum(1 for _ in reader.messages(topics=["/omr/state"]))
        assert reader.finished and "omr_rt.config" in reader.metadata  # each file stands alone
    assert states == summary["ticks"] > 3000  # 3 s, then the controlled stop


def test_hold_on_start_holds_where_it_armed(tmp_path, channel):
    """As systemd restarts the daemon after a crash: a run left the robot away from where it started;
    a daemon started with on_start = "hold" holds that pose instead of driving to the daisy's start."""
    run_cfg = write_config(tmp_path, name="run.toml")  # config/omr.toml: on_start = "trajectory"
    hold_cfg = write_config(tmp_path, "[daemon]\non_start = \"hold\"\n", name="hold.toml")
    sim = ProcessSim(channel, run_cfg)
    first = start_daemon(channel, run_cfg, "--duration", 30, log=tmp_path / "first.mcap")
    time.sleep(4.0)
    first.send_signal(signal.SIGTERM)
    first_code, first_summary, first_err = finish(first)
    assert first_code == 0, (first_summary and first_summary["exit_reason"], first_err)
    moved = [m["q"] for _, _, m in McapLog(tmp_path / "first.mcap").messages(topics=["/omr/state"])][-1]
    assert max(abs(v) for v in moved) > 0.1  # the plant started at the origin: this is where it is now
    code, summary, err = finish(start_daemon(channel, hold_cfg, "--duration", 3, log=tmp_path / "hold.mcap"))
    sim_summary = sim.stop()
    assert code == 0 and summary["trajectory"] == "hold", err
    states = [m for _, _, m in McapLog(tmp_path / "hold.mcap").messages(topics=["/omr/state"])]
    assert all(m["q_d"] == [0.0, 0.0, 0.0] for m in states)  # the pose where it armed: its odometry's origin
    after = [max(abs(v) for v in m["q"]) for m in states if m["t"] >= 2.0]
    assert after and max(after) < 0.01
    # the plant (the truth) is still about where the first run left it (a frictionless plant coasts on
    # at the speed below [daemon] rest_velocity it was stopped at, until the second daemon arms), not
    # near the daisy's start, a metre away
    assert max(abs(a - b) for a, b in zip(sim_summary["pose"], moved)) < 0.05


def test_lockstep_waits_for_a_stopped_logger_and_drops_nothing(tmp_path, channel):
    """In lockstep nothing is real time: with its logger stopped (SIGSTOP) for seconds -- far more
    batches than socket and backlog hold at lockstep's speed -- the daemon waits, and the log has
    every tick."""
    cfg = write_config(tmp_path, "[trajectory]\nduration_s = 30.0\n")
    log = tmp_path / "stalled.mcap"
    sim = ProcessSim(channel, cfg, lockstep=True)
    try:
        daemon = start_daemon(channel, cfg, "--lockstep", "--duration", 30, log=log)
        with open(f"/proc/{daemon.pid}/task/{daemon.pid}/children") as fh:
            deadline = time.monotonic() + 20
            while not (children := fh.read().split()) and time.monotonic() < deadline:
                time.sleep(0.05)
                fh.seek(0)
        logger = int(children[0])  # forked first
        time.sleep(1.0)
        os.kill(logger, signal.SIGSTOP)
        time.sleep(6.0)
        os.kill(logger, signal.SIGCONT)
        code, summary, err = finish(daemon, timeout=240)
    finally:
        sim.stop()
    assert code == 0, err
    assert summary["log_dropped_batches"] == 0 and summary["ticks"] > 30000
    ticks = [m["tick"] for _, _, m in McapLog(log).messages(topics=["/omr/timing"])]
    assert len(ticks) == summary["ticks"] and ticks == sorted(set(ticks))
