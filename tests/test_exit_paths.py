"""Every way out of an armed daemon ends in zero torque on every axis, then IDLE.

Each test runs firmware-sim and the daemon as processes on localcan with a third member that
records what the boards receive (:class:`busrecorder.BusRecorder`), takes one exit path, and
checks the frames on the bus and the summary's ``exit_reason``.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from omr_rt.logs.reader import McapLog

from busrecorder import BusRecorder, stopped_safely
from daemonrig import ROOT, finish, start_daemon, write_config
from simhost import ProcessSim


def run_path(tmp_path, channel, action=None, extra="", args=(), sim_faults=(), cmd=None, wait_s=1.0):
    """Start the simulator, the recorder and the daemon; ``action(daemon)`` ``wait_s`` after it
    began to control (start-up and arming take a second or two);
    returns (exit code, summary, stderr, the recorded frames, the log)."""
    # entered by a shaped approach, as a robot would: a stop then comes to rest at once, not after the
    # paper's initial error is made good (that takes about 3 s, which is [daemon] stop_timeout_s)
    cfg = write_config(tmp_path, "[trajectory]\napproach = \"shaped\"\n" + extra)
    log = tmp_path / "run.mcap"
    sim = ProcessSim(channel, cfg, extra=[a for f in sim_faults for a in ("--fault", f)])
    recorder = BusRecorder(channel)
    try:
        if cmd is None:
            daemon = start_daemon(channel, cfg, *args, log=log)
        else:
            daemon = subprocess.Popen([sys.executable, *cmd, "--interface", "localcan", "--channel", channel,
                                       "--config", str(cfg), "--json", "--log", str(log), *map(str, args)],
                                      cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if action is not None:
            recorder.wait_until_controlling()
            time.sleep(wait_s)
            assert daemon.poll() is None, daemon.communicate()
            action(daemon)
        code, summary, err = finish(daemon)
        time.sleep(0.1)  # the last frames reach the recorder
    finally:
        frames = recorder.stop()
        sim.stop()
    return code, summary, err, frames, log


def signal_of(sig):
    return lambda daemon: daemon.send_signal(sig)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_is_a_controlled_stop(tmp_path, channel, sig):
    code, summary, err, frames, _ = run_path(tmp_path, channel, signal_of(sig), args=("--duration", 30))
    assert code == 0, err
    assert summary["exit_reason"] == f"stopped: {sig.name}" and summary["stop"]["kind"] == "controlled"
    assert stopped_safely(frames)


def test_end_of_the_reference(tmp_path, channel):
    code, summary, err, frames, _ = run_path(tmp_path, channel, extra="at_end = \"stop\"\nduration_s = 2.0\n")
    assert code == 0, err
    assert summary["exit_reason"] == "stopped: reference finished" and summary["stop"]["kind"] == "controlled"
    assert stopped_safely(frames)


def test_a_fault_is_an_immediate_stop(tmp_path, channel):
    code, summary, err, frames, _ = run_path(tmp_path, channel, args=("--duration", 10),
                                             sim_faults=["stall:node=1,at=1.5"])
    assert code == 3, err
    assert summary["exit_reason"].startswith("fault: encoder data of node 1") and summary["state"] == "FAULT"
    assert summary["stop"]["kind"] == "immediate"
    assert stopped_safely(frames)


def test_a_fault_with_estop_on_fault_also_sends_estop(tmp_path, channel):
    code, summary, err, frames, _ = run_path(tmp_path, channel, extra="[daemon]\nestop_on_fault = true\n",
                                             args=("--duration", 10), sim_faults=["axis-error:node=2,at=1.5"])
    assert code == 3 and "node 2 reports axis error" in summary["exit_reason"], err
    assert stopped_safely(frames)
    estops = [ident >> 5 for _, ident, _ in frames if ident & 0x1F == 0x02]
    assert sorted(estops) == [0, 1, 2]


def logger_pid(daemon_pid: int) -> int:
    with open(f"/proc/{daemon_pid}/task/{daemon_pid}/children") as fh:
        return int(fh.read().split()[0])


def test_the_loggers_death_with_on_failure_stop(tmp_path, channel):
    kill_logger = lambda daemon: os.kill(logger_pid(daemon.pid), signal.SIGKILL)  # noqa: E731
    code, summary, err, frames, _ = run_path(tmp_path, channel, kill_logger,
                                             extra="[logging]\non_failure = \"stop\"\n", args=("--duration", 30))
    assert code == 0, err
    assert summary["exit_reason"] == "stopped: logging failed" and summary["stop"]["kind"] == "controlled"
    assert stopped_safely(frames)


def test_a_bug_in_the_loop(tmp_path, channel):
    code, summary, err, frames, log = run_path(tmp_path, channel, cmd=["tests/planted_bug.py", "2.0"],
                                               args=("--duration", 10))
    assert code == 1, err
    assert summary["exit_reason"] == "error: internal error: ZeroDivisionError: planted bug"
    assert summary["state"] == "ERROR" and summary["stop"]["kind"] == "immediate"
    assert stopped_safely(frames)
    bugs = [m for _, _, m in McapLog(log).messages(topics=["/omr/events"]) if m["event"] == "bug"]
    assert len(bugs) == 1 and "Traceback" in bugs[0]["detail"] and "planted bug" in bugs[0]["detail"]


def test_a_second_signal_during_the_stop_makes_it_immediate(tmp_path, channel):
    def twice(daemon):
        daemon.send_signal(signal.SIGTERM)
        time.sleep(0.05)  # the deceleration from the daisy's speed takes several tenths of a second
        daemon.send_signal(signal.SIGTERM)

    code, summary, err, frames, _ = run_path(tmp_path, channel, twice, args=("--duration", 30))
    assert code == 0, err
    assert summary["exit_reason"] == "stopped: SIGTERM; stopped at once on SIGTERM"
    assert summary["stop"]["kind"] == "immediate"
    assert stopped_safely(frames)


def test_sigterm_at_full_speed_decelerates_to_rest_inside_the_bounds(tmp_path, channel):
    code, summary, err, frames, log = run_path(tmp_path, channel, signal_of(signal.SIGTERM),
                                               args=("--duration", 30), wait_s=3.0)
    assert code == 0 and summary["stop"]["kind"] == "controlled", err
    lower, upper = summary["lower_bounds"], summary["upper_bounds"]
    states = [(t / 1e9, m) for _, t, m in McapLog(log).messages(topics=["/omr/state"])]
    began = states[-1][1]["t"] - summary["stop"]["duration_s"]
    running = [m for _, m in states if m["t"] < began]
    stopping = [(wall, m) for wall, m in states if m["t"] >= began]

    def violation(ms):
        return max(max(v - hi, lo - v, 0.0) for m in ms for v, lo, hi in zip(m["qdot"], lower, upper))

    speed_at_stop = max(abs(v) for v in stopping[0][1]["qdot_d"])
    assert speed_at_stop > 0.1  # it was moving
    assert violation([m for _, m in stopping]) <= violation(running)
    assert 0 < summary["stop"]["duration_s"] < 3.0  # [daemon] stop_timeout_s
    last_wall, last = stopping[-1]
    assert all(abs(v) < r for v, r in zip(last["qdot"], (0.01, 0.01, 0.02)))  # at rest ([daemon] rest_velocity)
    # the first IDLE request (arming sends none) came once it was at rest: after the last control step
    idle = min(stamp for stamp, ident, data in frames if ident & 0x1F == 0x07 and data[:1] == b"\x01")
    assert idle >= last_wall - 0.005
