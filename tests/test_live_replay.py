"""``omr-rt replay FILE.mcap --live``: a demo log served through the live server, from a real client."""

import signal
import subprocess
import sys
import time

from omr_rt.logs import layout
from omr_rt.logs.reader import McapLog

from daemonrig import ROOT, finish, start_daemon, write_config
from foxglove_client import FoxgloveClient
from simhost import ProcessSim
from test_live import free_port


def demo_log(tmp_path, channel):
    """The demo's run (the paper's daisy with BV) for 2 s, in lockstep: its log."""
    config = write_config(tmp_path)
    log = tmp_path / "demo.mcap"
    sim = ProcessSim(channel, config, lockstep=True)
    code, summary, err = finish(start_daemon(channel, config, "--lockstep", "--duration", 2, log=log))
    sim.stop()
    assert code == 0, err
    return log


def replay_live(log, port, *args):
    return subprocess.Popen([sys.executable, "-m", "omr_rt.cli.main", "replay", str(log), "--live", str(port),
                             *map(str, args)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_replay_live_delivers_every_state_message_in_order_and_follows_the_timeline(tmp_path, channel):
    log = demo_log(tmp_path, channel)
    logged = [(t, m) for _, t, m in McapLog(log).messages(topics=[layout.STATE_TOPIC])]
    frames = sum(1 for _ in McapLog(log).messages(topics=[layout.RX_TOPIC]))
    assert len(logged) >= 1900 and frames > 5000
    port = free_port()
    player = replay_live(log, port, "--speed", "2")
    try:
        with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
            assert client.pump_until(lambda: len(client.channels) >= len(layout.CHANNELS), 10.0)
            assert {"playbackControl", "time"} <= set(client.server_info["capabilities"])
            start = client.server_info["dataStartTime"]
            assert start["sec"] * 10**9 + start["nsec"] == min(t for _, t, _ in McapLog(log).messages())
            started = time.monotonic()
            client.subscribe([layout.STATE_TOPIC, layout.RX_TOPIC, "/tf"])  # playback starts now
            assert client.pump_until(lambda: len(client.received(layout.STATE_TOPIC)) == len(logged), 20.0)
            took = time.monotonic() - started
            states = client.decoded(layout.STATE_TOPIC)
            assert states == logged  # every one, in order, at its log time, as the log has it
            assert len(client.received(layout.RX_TOPIC)) == frames
            span_s = (logged[-1][0] - logged[0][0]) / 1e9
            assert span_s / 2 * 0.9 < took < span_s / 2 + 2.0  # the recorded spacing at --speed 2
            assert 0.9 * 50 * span_s <= len(client.received("/tf")) <= 50 * span_s + 2  # the views: [live] rate_hz

            # the timeline: back to the start, paused; then play: the same messages again from the first
            client.playback(play=False, speed=1.0, seek_ns=logged[0][0], request_id="back")
            client.pump(0.3)
            before = len(client.received(layout.STATE_TOPIC))
            client.pump(0.3)
            assert len(client.received(layout.STATE_TOPIC)) == before  # paused
            client.playback(play=True, speed=1.0, request_id="play")
            assert client.pump_until(lambda: len(client.received(layout.STATE_TOPIC)) >= before + 100, 5.0)
            again = client.decoded(layout.STATE_TOPIC)[before:]
            assert again == logged[:len(again)]
        player.send_signal(signal.SIGTERM)
        out, err = player.communicate(timeout=20)
    finally:
        if player.poll() is None:
            player.kill()
            player.communicate()
    assert player.returncode == 0, err
    assert out.startswith("played ") and "serving" in err
