"""Crash and resource faults: SIGKILL at random moments, a full disk."""

import os
import random
import resource
import signal
import time

import pytest
from mcap.records import Message
from mcap.stream_reader import StreamReader

from omr_rt.logs.reader import McapLog

from daemonrig import finish, start_daemon, write_config
from simhost import ProcessSim


def mcap_library_messages(path) -> int:
    """Messages the mcap library's own stream reader gets out of a (perhaps cut) file."""
    count = 0
    try:
        with open(path, "rb") as fh:
            for record in StreamReader(fh).records:
                count += isinstance(record, Message)
    except Exception:
        pass  # cut short: everything before was read
    return count


def wait_until_running(daemon, log, timeout=30.0):
    """Until the loop's first chunk is on disk (the daemon imports, locks its memory and arms first)."""
    deadline = time.monotonic() + timeout
    while mcap_library_messages(log) == 0:
        assert daemon.poll() is None, daemon.communicate()
        assert time.monotonic() < deadline, "the daemon wrote no chunk"
        time.sleep(0.05)


def kill_trials(tmp_path, channel, cli, trials, seed):
    rng = random.Random(seed)
    cfg = write_config(tmp_path)
    sim = ProcessSim(channel, cfg)
    try:
        for k in range(trials):
            log = tmp_path / f"kill-{k}.mcap"
            daemon = start_daemon(channel, cfg, "--duration", 30, log=log, start_new_session=True)
            wait_until_running(daemon, log)
            time.sleep(rng.uniform(0.0, 2.5))  # a random moment of the run
            assert daemon.poll() is None, daemon.communicate()
            killed_at = time.time()
            os.killpg(daemon.pid, signal.SIGKILL)  # the daemon and its logger
            daemon.communicate()
            reader = McapLog(log)
            stamps = [t for _, t, _ in reader.messages(topics=["/omr/state"])]
            assert not reader.finished and stamps, reader.status()
            lost = killed_at - stamps[-1] / 1e9
            assert lost <= 1.0 + 0.3, (k, lost)  # at most a chunk (1 s) and its compression
            assert mcap_library_messages(log) == reader.message_records  # a batch of frames is one record
            replay = cli("replay", log, "--json")
            assert replay.returncode == 0 and "not finished" in replay.stdout, replay.stderr
            time.sleep(0.6)  # the boards' watchdogs drop the axes to IDLE before the next trial
    finally:
        sim.stop()


def test_sigkill_trials_quick(tmp_path, channel, cli):
    kill_trials(tmp_path, channel, cli, trials=3, seed=1)


@pytest.mark.slow
def test_sigkill_trials_soak(tmp_path, channel, cli):
    kill_trials(tmp_path, channel, cli, trials=20, seed=2)


def limit_file_size(size):
    def setup():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return setup


@pytest.mark.parametrize("policy", ["continue", "stop"])
def test_full_disk(tmp_path, channel, policy):
    cfg = write_config(tmp_path, f"[logging]\non_failure = \"{policy}\"\nchunk_interval_s = 0.2\n")
    log = tmp_path / "full.mcap"
    sim = ProcessSim(channel, cfg)
    code, summary, err = finish(start_daemon(channel, cfg, "--duration", 4, log=log,
                                             preexec_fn=limit_file_size(400_000)))
    sim.stop()
    assert code == 0 and "Traceback" not in err
    assert "omr-rt: logger: stopped writing" in err and err.count("\n") == 1
    assert summary["log_failed_at_s"] is not None and 0 < summary["log_failed_at_s"] < 4.0
    assert f"logger: ended with exit code 1: {log} holds only its complete chunks" in summary["warnings"]
    assert log.stat().st_size <= 400_000
    reader = McapLog(log)
    states = [m["t"] for _, _, m in reader.messages(topics=["/omr/state"])]
    assert states and states[-1] <= summary["log_failed_at_s"] + 0.1  # the file ends where logging stopped
    if policy == "continue":
        assert summary["exit_reason"] == "stopped: reference finished"
        # controlled to the end after logging stopped (ticks a VM stall skipped are counted apart)
        assert summary["ticks"] + summary["skipped_ticks"] >= 3990 and summary["ticks"] > 3500, \
            (summary["ticks"], summary["skipped_ticks"])
    else:
        assert summary["exit_reason"] == "stopped: logging failed" and summary["stop"]["kind"] == "controlled"
        # the stop began within 0.2 s of the failure, and took its deceleration's time
        assert summary["ticks"] < (summary["log_failed_at_s"] + 0.2 + summary["stop"]["duration_s"]) * 1e3


def test_the_logger_runs_as_a_background_job_off_the_loops_cpu(tmp_path):
    """The loop's CPU stays the loop's: the logger's encoding and zstd would evict its caches while
    it sleeps. Off it, the logger is a batch job at nice 10: it never preempts the simulator holding
    the bus lock on a wake-up, and still gets about a tenth of a CPU beside a busy process at nice 0
    (at SCHED_IDLE it got none: under load the daemon ended with a log of its header alone)."""
    from omr_rt.logs.logger import LogClient
    from omr_rt.realtime.setup import BACKGROUND_NICE, background_cpus

    cpus = os.cpu_count() or 1
    assert background_cpus([]) == set(range(cpus))
    assert background_cpus(range(cpus)) == set(range(cpus))  # nothing left: anywhere
    if cpus > 1:
        assert background_cpus([cpus - 1]) == set(range(cpus - 1))
    loop = [cpus - 1] if cpus > 1 else []
    client = LogClient(tmp_path, tmp_path / "idle.mcap", "<test>", "", loop_cpus=loop)
    wanted = (os.SCHED_BATCH, BACKGROUND_NICE, background_cpus(loop))
    got = lambda: (os.sched_getscheduler(client.pid), os.getpriority(os.PRIO_PROCESS, client.pid),  # noqa: E731
                   os.sched_getaffinity(client.pid))
    try:
        deadline = time.monotonic() + 10  # the child sets them just after the fork
        while got() != wanted and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got() == wanted
    finally:
        assert client.close() == 0
    log = McapLog(tmp_path / "idle.mcap")
    assert list(log.messages()) == [] and log.finished  # an empty run, but a finished file


def test_a_logger_that_cannot_finish_is_killed_and_said(tmp_path):
    """A logger that gets no CPU (stopped here) is killed when close's time is up, and the run
    says so in one line naming the file, since the person studies the run from it."""
    from omr_rt.logs.logger import LogClient, logger_outcome

    client = LogClient(tmp_path, tmp_path / "stalled.mcap", "<test>", "")
    os.kill(client.pid, signal.SIGSTOP)
    started = time.monotonic()
    code = client.close(timeout_s=0.5)
    assert code == -9 and time.monotonic() - started < 5
    line = logger_outcome(code, tmp_path / "stalled.mcap", 0.5)
    assert line.startswith(f"logger: {tmp_path / 'stalled.mcap'} was not finished within 0.5 s") and "\n" not in line
    assert logger_outcome(0, tmp_path / "stalled.mcap") is None
    assert logger_outcome(1, "x.mcap") == "logger: ended with exit code 1: x.mcap holds only its complete chunks"
