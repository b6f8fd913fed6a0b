"""omr-rt replay on logs from lockstep runs with known results, and MCAP in python-can's tools."""

import json
import shutil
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


def lockstep_run(folder, encoding: str):
    """One 3 s lockstep run of the daemon against the simulator: (log, run --json summary)."""
    import os
    os.environ.setdefault("OMR_LOCALCAN_DIR", str(folder))
    # lockstep is fast: many chunks
    cfg = write_config(folder, f'[logging]\nchunk_interval_s = 0.02\nencoding = "{encoding}"\n', name=f"{encoding}.toml")
    sim = ProcessSim(f"replay-{encoding}", cfg, lockstep=True)
    code, summary, err = finish(start_daemon(f"replay-{encoding}", cfg, "--lockstep", "--duration", 3,
                                             log=folder / f"run-{encoding}.mcap"))
    sim.stop()
    assert code == 0, err
    return folder / f"run-{encoding}.mcap", summary


@pytest.fixture(scope="module")
def lockstep_log(tmp_path_factory):
    """The daemon's default encoding, CDR."""
    return lockstep_run(tmp_path_factory.mktemp("replay"), "cdr")


@pytest.fixture(scope="module")
def json_lockstep_log(tmp_path_factory):
    return lockstep_run(tmp_path_factory.mktemp("replay-json"), "json")


@pytest.fixture(params=["cdr", "json"])
def either_log(request):
    """The same tests over a log in either encoding."""
    return request.getfixturevalue("lockstep_log" if request.param == "cdr" else "json_lockstep_log")


def test_report_has_the_keys_and_values_of_run_json(either_log, cli):
    log, run_summary = either_log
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


def test_rerun_with_the_same_config_reproduces_the_torques(either_log):
    log, summary = either_log
    same = rerun(log)
    assert same["steps"] == summary["ticks"]
    # the same float64 inputs through the same code: the float32 torques on the wire exactly
    assert same["max_torque_difference_nm"] == [0.0, 0.0, 0.0]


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


def test_python_can_round_trip_mcap_asc(either_log, tmp_path):
    log, _ = either_log
    asc = tmp_path / "run.asc"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(log), str(asc)], check=True,
                   capture_output=True)
    original = [(m.arbitration_id, bytes(m.data), m.is_rx, m.is_remote_frame) for m in can.LogReader(str(log))]
    converted = [(m.arbitration_id, bytes(m.data), m.is_rx, m.is_remote_frame) for m in can.LogReader(str(asc))]
    assert len(original) > 18000 and converted == original
    ours = [m.timestamp for m in can.LogReader(str(log))]
    theirs = [m.timestamp for m in can.LogReader(str(asc))]
    assert max(abs((a - ours[0]) - (b - theirs[0])) for a, b in zip(ours, theirs)) < 2e-6  # ASC has us


def test_candump_log_export(either_log, tmp_path):
    log, _ = either_log
    out = tmp_path / "run.log"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(log), str(out)], check=True, capture_output=True)
    lines = out.read_text().splitlines()
    first = lines[0].split()
    assert first[0].startswith("(") and first[0].endswith(")") and "#" in first[2]
    assert sum(1 for line in lines if "#" in line) == sum(1 for _ in can.LogReader(str(log)))


def test_can_logger_writes_mcap_that_replay_reads(tmp_path, channel):
    out = tmp_path / "logger.mcap"
    # Ctrl-C as a person gives it (a test run started in the background inherits SIGINT ignored)
    interruptible = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    logger = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "localcan", "-c", channel,
                               "-f", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              preexec_fn=interruptible)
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


def test_the_same_run_logged_both_ways_replays_the_same(json_lockstep_log, tmp_path, cli):
    """The JSON log's records written again as CDR by the logger's own code: every message reads back
    the same (but the four state fields CDR leaves out), and replay --json says the same."""
    from omr_rt.logs.cdr import LEFT_OUT
    from omr_rt.logs.reader import McapLog
    from relog import relog

    log, _ = json_lockstep_log
    as_cdr = tmp_path / "as-cdr.mcap"
    relog(log, as_cdr, "cdr")
    json_messages = list(McapLog(log).messages())
    cdr_log = McapLog(as_cdr)
    cdr_messages = list(cdr_log.messages())
    assert set(cdr_log.encodings.values()) == {"cdr"}
    left_out = LEFT_OUT["/omr/state"]
    assert len(cdr_messages) == len(json_messages) > 20000
    for (topic, t, message), (cdr_topic, cdr_t, cdr_message) in zip(json_messages, cdr_messages):
        expected = {k: v for k, v in message.items() if k not in left_out} if topic == "/omr/state" else message
        assert (cdr_topic, cdr_t, cdr_message) == (topic, t, expected)
    # a tick's frames are one record: about 4 records a tick instead of 9
    assert cdr_log.message_records < 0.6 * cdr_log.recovered
    # python-can: a can.Message per frame, in the same order, with the same bus timestamps
    def can_frames(path):
        return [(m.timestamp, m.arbitration_id, m.is_rx, m.is_remote_frame, m.dlc, bytes(m.data))
                for m in can.LogReader(str(path))]
    assert can_frames(as_cdr) == can_frames(log) and len(can_frames(log)) > 18000
    replayed = [json.loads(cli("replay", path, "--json").stdout) for path in (log, as_cdr)]
    for summary in replayed:
        del summary["log"]
    assert replayed[0] == replayed[1] and replayed[0]["ticks"] > 3000
    assert as_cdr.stat().st_size < 0.75 * log.stat().st_size


def test_the_mcap_librarys_own_decoders_read_every_message(lockstep_log):
    """mcap's reader with mcap-ros2-support's decoder, as a tool of someone else's would read the file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from omr_rt.logs.cdr import LEFT_OUT
    from omr_rt.logs.reader import McapLog

    ours = list(McapLog(lockstep_log[0]).messages())
    frames = iter(m for t, _, m in ours if t.startswith("/can/"))
    others = iter((t, ns, m) for t, ns, m in ours if not t.startswith("/can/"))
    decoded = 0
    with open(lockstep_log[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert {c.message_encoding for c in reader.get_summary().channels.values()} == {"cdr"}
        for schema, channel, message, value in reader.iter_decoded_messages(log_time_order=False):
            decoded += 1
            if channel.topic.startswith("/can/"):
                for frame in value.frames:
                    theirs = {k: getattr(frame, k) for k in frame.__slots__}
                    assert dict(theirs, data=list(theirs["data"])) == next(frames)
            else:
                topic, ns, mine = next(others)
                assert (channel.topic, message.log_time) == (topic, ns)
                theirs = {k: getattr(value, k) for k in value.__slots__}
                if topic == "/omr/boards":  # null is NaN on the wire; the error names are decoded from the bits
                    theirs = {k: None if v != v else v for k, v in theirs.items()}
                    mine = {k: v for k, v in mine.items() if k not in LEFT_OUT[topic]}
                assert theirs == mine
    assert decoded > 10000 and next(frames, None) is None and next(others, None) is None


FOXGLOVE = ROOT / "tests" / "foxglove"


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed (make tools installs it)")
def test_foxglove_decodes_every_message(either_log):
    """Foxglove's own reader and decoders (@mcap/core, @foxglove/rosmsg2-serialization, run by node)
    read every message of the file, in either encoding, to the values our reader gives."""
    from omr_rt.logs.cdr import LEFT_OUT
    from omr_rt.logs.reader import McapLog

    assert (FOXGLOVE / "node_modules" / "@mcap" / "core").is_dir(), "run make tools (npm install in tests/foxglove)"
    out = subprocess.run(["node", "read_mcap.mjs", str(either_log[0])], cwd=FOXGLOVE, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    theirs, ours = {}, {}
    for line in out.stdout.splitlines():
        topic, _, value = json.loads(line)
        theirs.setdefault(topic, []).extend(value["frames"] if "frames" in value else [value])  # a CDR batch
    log = McapLog(either_log[0])
    for topic, _, value in log.messages():
        if topic == "/omr/boards" and log.encodings[topic] == "cdr":  # null is NaN on the wire (JSON.stringify's null); names from the bits
            value = {k: v for k, v in value.items() if k not in LEFT_OUT[topic]}
        ours.setdefault(topic, []).append(value)
    assert theirs.keys() == ours.keys() and sum(map(len, ours.values())) > 20000
    def number(v):  # JavaScript has one number type: 0.0 comes back as 0
        if isinstance(v, dict):
            return {k: number(x) for k, x in v.items()}
        if isinstance(v, list):
            return [number(x) for x in v]
        return float(v) if isinstance(v, int) and not isinstance(v, bool) else v

    def canonical(values):  # Foxglove reads in log-time order, ours in file order
        return sorted(json.dumps(number(v), sort_keys=True) for v in values)

    for topic in ours:
        assert canonical(theirs[topic]) == canonical(ours[topic]), topic
