"""omr-rt replay on logs from lockstep runs with known results, and MCAP in python-can's tools."""

import json
import signal
import subprocess
import sys
import time

import can
import pytest

from omr_rt import config as config_mod
from omr_rt.analysis.replay import report
from omr_rt.analysis.rerun import rerun

from daemonrig import ROOT, finish, start_daemon, write_config
from simhost import ProcessSim


@pytest.fixture(scope="module")
def lockstep_log(tmp_path_factory):
    """One 3 s lockstep run of the daemon against the simulator: (log, run --json summary)."""
    folder = tmp_path_factory.mktemp("replay")
    import os
    os.environ.setdefault("OMR_LOCALCAN_DIR", str(folder))
    cfg = write_config(folder, "[logging]\nchunk_interval_s = 0.02\n")  # lockstep is fast: many chunks
    sim = ProcessSim("replay-fixture", cfg, lockstep=True)
    code, summary, err = finish(start_daemon("replay-fixture", cfg, "--lockstep", "--duration", 3,
                                             log=folder / "run.mcap"))
    sim.stop()
    assert code == 0, err
    return folder / "run.mcap", summary


def test_report_has_the_keys_and_values_of_run_json(lockstep_log, cli):
    log, run_summary = lockstep_log
    result = cli("replay", log, "--json")
    assert result.returncode == 0, result.stderr
    replayed = json.loads(result.stdout)
    for key in ("controller", "trajectory", "duration_s", "max_abs_velocity", "max_bound_violation",
                "time_inside_bounds_s", "time_to_converge_s", "max_abs_torque", "final_position_error",
                "ticks", "deadline_misses", "skipped_ticks", "compute_us", "wake_latency_us", "exit_reason",
                "exit_code", "mode", "state"):
        assert replayed[key] == run_summary[key], key
    assert replayed["frames"] == run_summary["frames"]
    # 3 s of the daisy, then the controlled stop's ticks
    assert replayed["ticks"] == run_summary["ticks"] > 3000 and replayed["finished"] is True
    assert replayed["frames_by_id"]["tx"]["0x00E"] == run_summary["ticks"] + 1  # every tick + the zero at the end
    assert [e["event"] for e in replayed["events"]] == ["commands", "starting", "preflight", "preflight-done", "arming",
                                                        "running", "stopping", "stopped"]


def test_rerun_with_the_same_config_reproduces_the_torques(lockstep_log):
    log, summary = lockstep_log
    same = rerun(log)
    assert same["steps"] == summary["ticks"]
    assert same["max_abs_difference_nm"] <= 1e-5


def test_rerun_with_a_changed_gain_differs(lockstep_log, tmp_path, cli):
    log, summary = lockstep_log
    new = write_config(tmp_path, "[controller]\nomega_n = [6.0, 6.0, 6.0]\nxi = [0.85, 0.85, 0.85]\n"
                       "lower_bounds = [-0.2, -0.2, -0.35]\nupper_bounds = [0.25, 0.25, 0.3]\n", base=False)
    changed = rerun(log, config_mod.load_file(new))
    assert changed["max_abs_difference_nm"] > 0.01
    result = cli("replay", log, "--rerun", "--config", new)
    assert result.returncode == 0 and f"re-ran {summary['ticks']} control steps" in result.stdout


@pytest.mark.parametrize("fraction", [0.05, 0.33, 0.5, 0.77, 0.999])
def test_truncated_log_reports_what_it_recovered(lockstep_log, tmp_path, fraction, cli):
    """Cuts at several points, most of them inside a chunk."""
    log, _ = lockstep_log
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    result = cli("replay", cut, "--json")
    assert result.returncode == 0 and "Traceback" not in result.stderr
    summary = json.loads(result.stdout)
    assert summary["finished"] is False
    assert "not finished" in summary["file_status"]
    full = report(log)
    assert 0 < summary["recovered_messages"] <= full["recovered_messages"]
    if fraction < 0.9:  # cut inside the data: whole chunks lost
        assert summary["recovered_messages"] < full["recovered_messages"]
        assert summary["ticks"] < full["ticks"]


def test_not_an_mcap_file_is_one_clear_line(tmp_path, cli):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello world" * 10)
    result = cli("replay", bad)
    assert result.returncode == 1 and result.stderr.startswith("omr-rt: error:")
    assert result.stderr.count("\n") == 1
    assert cli("replay", tmp_path / "missing.mcap").returncode == 1


def test_plot_and_compare(lockstep_log, tmp_path, cli):
    log, _ = lockstep_log
    result = cli("replay", log, "--plot", tmp_path / "p.png", "--compare", log)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "p.png").stat().st_size > 50_000


def test_python_can_round_trip_mcap_asc(lockstep_log, tmp_path):
    log, _ = lockstep_log
    asc = tmp_path / "run.asc"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(log), str(asc)], check=True,
                   capture_output=True)
    original = [(m.arbitration_id, bytes(m.data), m.is_rx, m.is_remote_frame) for m in can.LogReader(str(log))]
    converted = [(m.arbitration_id, bytes(m.data), m.is_rx, m.is_remote_frame) for m in can.LogReader(str(asc))]
    assert len(original) > 18000 and converted == original
    ours = [m.timestamp for m in can.LogReader(str(log))]
    theirs = [m.timestamp for m in can.LogReader(str(asc))]
    assert max(abs((a - ours[0]) - (b - theirs[0])) for a, b in zip(ours, theirs)) < 2e-6  # ASC has us


def test_candump_log_export(lockstep_log, tmp_path):
    log, _ = lockstep_log
    out = tmp_path / "run.log"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(log), str(out)], check=True, capture_output=True)
    lines = out.read_text().splitlines()
    first = lines[0].split()
    assert first[0].startswith("(") and first[0].endswith(")") and "#" in first[2]
    assert sum(1 for line in lines if "#" in line) == sum(1 for _ in can.LogReader(str(log)))


def test_can_logger_writes_mcap_that_replay_reads(tmp_path, channel):
    out = tmp_path / "logger.mcap"
    logger = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "localcan", "-c", channel,
                               "-f", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(1.5)  # the logger joins the bus
    with can.Bus(interface="localcan", channel=channel) as bus:
        for k in range(100):
            bus.send(can.Message(arbitration_id=0x009 + (k % 3) * 0x20, data=bytes(8), is_extended_id=False))
            time.sleep(0.001)
    time.sleep(0.3)
    logger.send_signal(signal.SIGINT)
    logger.communicate(timeout=20)
    summary = report(out)
    assert summary["frames"]["rx"] == 100
    assert summary["frames_by_id"]["rx"] == {"0x009": 34, "0x029": 33, "0x049": 33}


def test_to_bus_keeps_the_recorded_spacing(tmp_path, channel):
    src = tmp_path / "spaced.mcap"
    with can.Logger(str(src)) as writer:
        for k in range(40):  # 25 ms apart
            writer(can.Message(timestamp=100.0 + 0.025 * k, arbitration_id=k, data=bytes([k]), is_extended_id=False))
    import threading

    got = []
    with can.Bus(interface="localcan", channel=channel) as sniffer:
        def sniff():  # localcan stamps frames on reception: read as they come
            while (msg := sniffer.recv(3.0)) is not None:
                got.append(msg)
                if len(got) == 40:
                    return

        thread = threading.Thread(target=sniff)
        thread.start()
        # a process of its own: the sender whose spacing is measured must not share this
        # process's interpreter lock with the sniffing thread
        result = subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "replay", str(src), "--to-bus",
                                 "--interface", "localcan", "--channel", channel, "--speed", "2"],
                                cwd=ROOT, capture_output=True, text=True)
        thread.join()
        assert result.returncode == 0, result.stderr
    assert [m.arbitration_id for m in got] == list(range(40))
    gaps = [b.timestamp - a.timestamp for a, b in zip(got, got[1:])]
    # 12.5 ms at 2x; each gap within 8 ms (one stall of the shared VM lengthens a gap, and the
    # absolute schedule shortens the next), and the whole within 2 %
    assert all(abs(g - 0.0125) < 0.008 for g in gaps), gaps
    assert abs((got[-1].timestamp - got[0].timestamp) - 39 * 0.0125) < 0.02 * 39 * 0.0125 + 0.002


def test_replay_usage_errors(lockstep_log, cli):
    log, _ = lockstep_log
    assert cli("replay", log, "--to-bus").returncode == 2
    assert "--config goes with --rerun" in cli("replay", log, "--config", "x.toml").stderr


def test_can_player_plays_an_mcap_file(tmp_path, channel):
    src = tmp_path / "play.mcap"
    with can.Logger(str(src)) as writer:
        for k in range(20):
            writer(can.Message(timestamp=10.0 + 0.005 * k, arbitration_id=0x100 + k, data=bytes([k]),
                               is_extended_id=False))
    with can.Bus(interface="localcan", channel=channel) as sniffer:
        result = subprocess.run([sys.executable, "-m", "can.player", "-i", "localcan", "-c", channel, str(src)],
                                cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
        got = []
        while (msg := sniffer.recv(0.5)) is not None:
            got.append((msg.arbitration_id, bytes(msg.data)))
    assert got == [(0x100 + k, bytes([k])) for k in range(20)]


def test_a_second_pass_over_one_mcaplog_is_refused_not_empty(lockstep_log):
    from omr_rt.errors import LogError
    from omr_rt.logs.reader import McapLog

    log = McapLog(lockstep_log[0])
    assert sum(1 for _ in log.messages(topics=["/omr/timing"])) == lockstep_log[1]["ticks"]
    with pytest.raises(LogError, match="read once already"):
        next(log.messages())
