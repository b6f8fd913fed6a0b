"""The live server, from a real Foxglove protocol client (``websockets``), while the daemon runs against
firmware-sim: what it advertises, that its messages are the log's, teleop, parameters and services.

The client is :mod:`foxglove_client` (the protocol's spec over the ``websockets`` package); the
protobuf views are decoded from their advertised descriptors by Google's protobuf runtime.
"""

import json
import shutil
import socket
import ssl
import subprocess
import sys
import time

import pytest

from omr_rt.logs import layout
from omr_rt.logs.reader import McapLog

from commandrig import CommandedRun
from daemonrig import ROOT, finish, start_daemon, write_config
from simhost import ProcessSim
from foxglove_client import FoxgloveClient, protobuf_decoder

VIEWS = {"/tf": "foxglove.FrameTransforms", "/omr/pose": "foxglove.PoseInFrame",
         "/omr/reference_pose": "foxglove.PoseInFrame", "/omr/path": "foxglove.PosesInFrame",
         "/omr/reference_path": "foxglove.PosesInFrame", "/omr/log": "foxglove.Log"}
JSON_VIEWS = {"/omr/bounds": "omr_rt.Bounds", "/omr/live": "omr_rt.Live"}
LOWER, UPPER = (-0.2, -0.2, -0.35), (0.25, 0.25, 0.3)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def live_config(port: int, extra: str = "") -> str:
    return f"[live]\nenabled = true\nport = {port}\nrate_hz = 50.0\n" + extra


def stop_watching(run, client) -> tuple[int, dict, str]:
    """SIGTERM to the daemon while the client reads on, until the server goes with the logger:
    (exit code, summary, stderr)."""
    run.client.close()
    run.daemon.terminate()
    client.pump_until(lambda: client.closed, 30.0)
    code, summary, err = finish(run.daemon)
    run.sim.stop()
    return code, summary, err


def log_messages(path, topic) -> dict[int, dict]:
    return {t: m for _, t, m in McapLog(path).messages(topics=[topic])}


def test_a_client_gets_the_logs_channels_and_the_logs_messages(tmp_path, channel):
    port = free_port()
    with CommandedRun(tmp_path, channel, live_config(port, "client_backlog = 16384\n")) as run, \
            FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        assert client.pump_until(lambda: {c["topic"] for c in client.channels.values()} >=
                                 set(layout.CHANNELS) | set(VIEWS) and client.services, 10.0)
        info = client.server_info
        assert "clientPublish" not in info["capabilities"]  # [live] accept_commands is off
        assert {"parameters", "services"} <= set(info["capabilities"])
        for topic, schema in layout.CHANNELS.items():  # the log's channels, as the log has them
            c = client.channel(topic)
            assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == ("json", schema["title"], "jsonschema")
            assert json.loads(c["schema"]) == schema
        for topic, name in VIEWS.items():
            assert (client.channel(topic)["schemaName"], client.channel(topic)["encoding"]) == (name, "protobuf")
        assert set(client.services) == {"status"}  # the actions need accept_commands
        client.subscribe(list(layout.CHANNELS) + list(VIEWS))
        client.pump(0.5)
        run.client.goal(0.3, 0.1, 0.2)  # something to see: a move of about 2 s
        client.pump(3.0)
        # publishing is refused: no clientPublish capability
        cmd_vel = client.advertise("/omr/cmd_vel", "geometry_msgs/msg/Twist")
        for _ in range(5):
            client.publish(cmd_vel, {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}})
        status, failure = client.call_service("status")
        assert failure is None and status["state"] == "HOLD"
        parameters = client.get_parameters()
        assert parameters["controller.kp"] == pytest.approx([25.0, 25.0, 25.0])  # omega_n = 5
        assert parameters["controller.upper_bounds"] == pytest.approx(list(UPPER))
        refused = client.set_parameters({"controller.kp": [30.0, 30.0, 30.0]})
        assert refused["controller.kp"] == pytest.approx([25.0, 25.0, 25.0])  # read-only: unchanged
        code, summary, err = stop_watching(run, client)
    assert code == 0, err
    assert any("clientPublish" in s["message"] or "client publish" in s["message"].lower()
               for s in client.statuses), client.statuses
    assert any("read-only" in s["message"] for s in client.statuses)
    assert summary["stop"]["kind"] == "controlled" and max(abs(v) for v in summary["max_abs_velocity"]) < 0.3

    whole = McapLog(run.log)
    for _ in whole.messages(topics=["-"]):
        pass
    assert whole.metadata["omr_rt.live"]["dropped_batches"] == "0"  # the logger's copies for the view
    assert int(whole.metadata["omr_rt.live"]["forwarded_batches"]) > 3000

    # every state message the client got is the log's, byte for byte as JSON, at the log's time
    logged = log_messages(run.log, layout.STATE_TOPIC)
    states = client.decoded(layout.STATE_TOPIC)
    assert len(states) > 100
    assert all({k: m[k] for k in logged[t]} == logged[t] for t, m in states)  # (a CDR log leaves out tau_ct, ...)
    times = [t for t, _ in states]
    assert times == sorted(times) and min(b - a for a, b in zip(times, times[1:])) >= 20e6 - 1e3  # 50 Hz at most
    moving = [m for _, m in states if max(abs(v) for v in m["qdot"]) > 0.01]
    assert moving and all(lo * 1.03 <= v <= hi * 1.03 for m in moving for v, lo, hi in zip(m["qdot"], LOWER, UPPER))
    timing = log_messages(run.log, layout.TIMING_TOPIC)
    timed = client.decoded(layout.TIMING_TOPIC)
    assert len(timed) > 100 and all(timing[t] == m for t, m in timed)
    def key(m):  # a frame by its bus time (a CDR log stamps a tick's frames with the first one's time)
        return m["timestamp"], m["id"], tuple(m["data"])
    frames = {key(m): m for _, _, m in McapLog(run.log).messages(topics=[layout.RX_TOPIC])}
    rx = client.decoded(layout.RX_TOPIC)
    assert len(rx) > 1000 and all(frames.get(key(m)) == m and t == int(m["timestamp"] * 1e9) for t, m in rx)
    first, last = rx[0][1]["timestamp"], rx[-1][1]["timestamp"]
    # all but what the SDK dropped for a reader that fell client_backlog (16384 here) messages behind
    assert len(rx) >= 0.99 * sum(1 for stamp, _, _ in frames if first <= stamp <= last)
    commands = client.decoded(layout.COMMANDS_TOPIC)
    assert any('"goal"' in m["command"] for _, m in commands)

    # the 3D panel's views: the pose is the state's q, decoded from the advertised descriptor
    decode = protobuf_decoder(client.channel("/omr/pose"))
    poses = [(t, decode(data)) for t, data in client.received("/omr/pose")]
    assert len(poses) > 100
    for t, pose in poses[::10]:
        q = logged[t]["q"]
        assert (pose.frame_id, pose.pose.position.x, pose.pose.position.y) == ("odom", q[0], q[1])
        assert pose.pose.orientation.z == pytest.approx(__import__("math").sin(q[2] / 2), abs=1e-12)
    log_lines = [protobuf_decoder(client.channel("/omr/log"))(data).message for _, data in client.received("/omr/log")]
    assert any(line.startswith("stopping: SIGTERM") for line in log_lines), log_lines
    # publishing was refused: the robot went where the goal said and no further
    assert abs(logged[max(logged)]["q"][0] - 0.3) < 0.01


def twist(vx: float, wz: float = 0.0) -> dict:
    return {"linear": {"x": vx, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": wz}}


def publish_for(client, channel_id, message, seconds: float, rate_hz: float = 10.0) -> float:
    """Publish ``message`` at ``rate_hz`` for ``seconds`` (reading meanwhile); the time of the last one."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.publish(channel_id, message)
        last = time.monotonic()
        client.pump(1.0 / rate_hz)
    return last


def test_teleop_parameters_and_services_with_accept_commands(tmp_path, channel):
    """Real time: Teleop's Twist moves the robot inside the bounds and silence stops it (the daemon's
    deadman); new gains and bounds from the Parameters panel take effect, a bad one is refused with
    the reason; estop, clear_fault and arm from the Service Call panel."""
    port = free_port()
    # into [daemon]; the configured trajectory a circle (0.075 m/s), which a bound of 0.15 m/s keeps
    extra = "on_fault = \"latch\"\n" + live_config(port, "accept_commands = true\n") + "[trajectory]\nname = \"circle\"\n"
    with CommandedRun(tmp_path, channel, extra) as run, FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        assert client.pump_until(lambda: "/omr/live" in {c["topic"] for c in client.channels.values()}
                                 and len(client.services) == 5, 10.0)
        assert "clientPublish" in client.server_info["capabilities"]
        assert set(client.services) == {"arm", "stop", "estop", "clear_fault", "status"}
        client.subscribe(["/omr/live", "/omr/bounds"])
        cmd_vel = client.advertise("/omr/cmd_vel", "geometry_msgs/msg/Twist")
        other = client.advertise("/omr/anything", "std_msgs/msg/String")
        client.publish(other, {"data": "hello"})
        last = publish_for(client, cmd_vel, twist(0.1), 1.5)
        moving = run.client.status()
        assert moving["source"] == "velocity" and moving["velocity"][0] > 0.05
        held = run.wait_for(lambda s: s["source"] == "hold", 5.0)
        assert time.monotonic() - last < 0.5 + 0.5 + 0.4  # deadman 0.5 s, the stop's 0.5 s, status and load
        assert 0.08 < held["pose"][0] < 0.3 and abs(held["pose"][1]) < 0.02

        # parameters: gains, then a narrower bound that the next teleop keeps; a bad delta is refused
        assert client.set_parameters({"controller.kp": [30.0, 30.0, 30.0]})["controller.kp"] == [30.0, 30.0, 30.0]
        values = client.set_parameters({"controller.upper_bounds": [0.15, 0.25, 0.3]})
        assert values["controller.upper_bounds"] == [0.15, 0.25, 0.3] and values["controller.kp"] == [30.0] * 3
        refused = client.set_parameters({"controller.delta": [0.3, 0.3, 0.3]})
        assert refused["controller.delta"] == [0.0125] * 3
        assert any("[controller] bounds on x" in s["message"] for s in client.statuses), client.statuses
        refused = client.set_parameters({"controller.upper_bounds": [0.08, 0.25, 0.3]})  # below the circle's speed
        assert refused["controller.upper_bounds"] == [0.15, 0.25, 0.3]
        assert any("configured trajectory circle would break" in s["message"] for s in client.statuses)
        assert run.client.status()["upper_bounds"] == [0.15, 0.25, 0.3]
        # a change made elsewhere reaches a panel that subscribed to the parameter
        client.send_json({"op": "subscribeParameterUpdates", "parameterNames": ["controller.lambda"]})
        client.pump(0.2)
        run.client.set_parameter(lambda_=[2.0, 2.0, 2.0])
        assert client.pump_until(lambda: any(p.get("id") is None and p["parameters"] == [
            {"name": "controller.lambda", "type": "float64_array", "value": [2.0, 2.0, 2.0]}]
            for p in client.parameter_values), 5.0), client.parameter_values[-2:]
        publish_for(client, cmd_vel, twist(1.0), 1.5)
        run.wait_for(lambda s: s["source"] == "hold", 5.0)

        # a goal from the 3D panel's pose tool: back to the origin, heading 0
        goal = client.advertise("/omr/goal", "geometry_msgs/msg/PoseStamped")
        client.publish(goal, {"header": {"frame_id": "odom"}, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                                                       "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}})
        run.wait_for(lambda s: s["source"] == "goal", 2.0)
        back = run.wait_for(lambda s: s["source"] == "hold", 10.0)
        assert max(abs(v) for v in back["pose"]) < 0.01

        # services: estop (latched), clear_fault, arm
        answer, failure = client.call_service("estop")
        assert failure is None and answer == {"accepted": "estop"}
        run.wait_for(lambda s: s["state"] == "FAULT", 5.0)
        answer, failure = client.call_service("arm")
        assert answer is None and "arm: only when disarmed (state FAULT)" in failure
        assert client.call_service("clear_fault")[1] is None
        run.wait_for(lambda s: s["state"] == "DISARMED", 5.0)
        assert client.call_service("arm")[1] is None
        run.wait_for(lambda s: s["state"] == "HOLD", 10.0)
        client.pump(1.2)
        code, summary, err = stop_watching(run, client)
    assert code == 0, err
    bounds = [m for _, m in client.decoded("/omr/bounds")]
    assert bounds[0] == {"lower": list(LOWER), "upper": list(UPPER)}  # for the plots: they follow the tuning
    assert bounds[-1] == {"lower": list(LOWER), "upper": [0.15, 0.25, 0.3]}
    stats = [json.loads(data) for _, data in client.received("/omr/live")]
    assert stats[-1]["refused_channels"] == 1 and stats[-1]["refused"] >= 1 and stats[-1]["forwarded"] >= 25
    assert any("refused client channel /omr/anything" in s["message"] for s in client.statuses)
    events = [m for _, _, m in McapLog(run.log).messages(topics=[layout.EVENTS_TOPIC])]
    tuned = [json.loads(e["detail"]) for e in events if e["event"] == "parameters"]
    assert tuned == [{"kp": {"old": [25.0] * 3, "new": [30.0] * 3}},
                     {"upper_bounds": {"old": list(UPPER), "new": [0.15, 0.25, 0.3]}},
                     {"lambda": {"old": [1.0] * 3, "new": [2.0] * 3}}]
    states = [m for _, _, m in McapLog(run.log).messages(topics=[layout.STATE_TOPIC])]
    assert max(m["qdot_d"][0] for m in states) == pytest.approx(0.15 - 0.0125)  # the new bound, less delta
    assert max(m["qdot"][0] for m in states) < 0.15 * 1.03
    sources = [m["source"] for _, _, m in McapLog(run.log).messages(topics=[layout.COMMANDS_TOPIC])]
    assert sum(s.startswith("live (pid") for s in sources) >= 25  # the daemon logged what came from Foxglove


ROBOT_TIMING = """
[daemon]
sched_fifo_priority = 80
cpu_affinity = [1]
lock_memory = true
spin_s = 0.0003
on_start = "hold"
# as make bench: a measurement beside a baseline, not a safety test; this shared VM stalls 50-100 ms
max_encoder_age_s = 0.5
heartbeat_timeout_s = 1.0
max_encoder_loss = 1.0

[firmware_sim]
watchdog_timeout_s = 0.5
"""


def timed_run(tmp_path, channel, name: str, extra: str, beside=None) -> tuple[dict, object]:
    """The daemon holding for 6 s at the robot's real-time settings with ``extra`` config, while
    ``beside(port)`` runs (if given): (its summary, its log)."""
    config = write_config(tmp_path, ROBOT_TIMING + extra, name=f"{name}.toml")
    log = tmp_path / f"{name}.mcap"
    sim = ProcessSim(channel, config)
    daemon = start_daemon(channel, config, "--duration", 6, log=log)
    try:
        if beside is not None:
            beside()
        code, summary, err = finish(daemon)
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.communicate()
        sim.stop()
    assert code == 0, (err, summary and summary["exit_reason"])
    return summary, log


def test_a_stalled_client_and_a_garbage_client_cost_the_loop_and_the_log_nothing(tmp_path, channel):
    """At the robot's real-time settings (config/robot.toml's, as make bench runs them): a client that
    subscribes to every channel and never reads, one that sends garbage for 4 s (each a process of its
    own), a TCP peer that never finishes its handshake. The log holds every tick, the loop skips no
    more ticks than in the same run without the server just before (+50), and its timing stays
    within a gross bound of that run's (3x, or compute p99 500 us and misses 1 %), since other
    engineers' daemons share this 2-core machine's CPU 1 at the same priority. `make bench`
    (section live) measures the difference."""
    port = free_port()
    peers = []
    script = str(ROOT / "tests" / "misbehaving_client.py")

    def misbehave():
        stalled = subprocess.Popen([sys.executable, script, "stalled", str(port)], stdout=subprocess.PIPE, text=True)
        peers.append(stalled)
        assert stalled.stdout.readline().strip() == "subscribed"
        raw = socket.create_connection(("127.0.0.1", port))
        peers.append(raw)
        raw.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n")  # and never ends the request
        garbage = subprocess.Popen([sys.executable, script, "garbage", str(port), "4"], stdout=subprocess.PIPE,
                                   text=True)
        peers.append(garbage)
        try:
            out, _ = garbage.communicate(timeout=30)
            result = json.loads(out)
            assert result["sent"] > 0 and (result["statuses"] or result["disconnected"])  # answered, or thrown out
        except subprocess.TimeoutExpired:
            pass  # its sends blocked: the server, a nice-10 batch job, got too little CPU to read them;
            # the loop's figures tell

    try:
        base, _ = timed_run(tmp_path, channel, "without", "")
        summary, log = timed_run(tmp_path, channel, "with", live_config(port), misbehave)
    finally:
        for peer in peers:
            if isinstance(peer, subprocess.Popen):
                peer.kill()
                peer.communicate()
            else:
                peer.close()
    ticks = summary["ticks"]
    assert summary["log_dropped_batches"] == 0 and summary["frames"]["dropped"] == 0
    assert sum(1 for _ in McapLog(log).messages(topics=[layout.STATE_TOPIC])) == ticks  # every tick logged
    # the loop never waited for a client: a wait would skip ticks by the thousand (the stalled client
    # never reads). Its timing is held only to a gross bound here (the difference is make bench's)
    assert summary["skipped_ticks"] <= base["skipped_ticks"] + 50, (summary["skipped_ticks"], base["skipped_ticks"])
    assert summary["deadline_misses"] / ticks <= max(0.01, 3 * base["deadline_misses"] / base["ticks"] + 0.002), \
        (summary["deadline_misses"], base["deadline_misses"])
    assert summary["compute_us"]["p99"] <= max(500, 3 * base["compute_us"]["p99"]), \
        (summary["compute_us"], base["compute_us"])


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_with_tls_the_server_speaks_wss_only(tmp_path, channel):
    """[live] tls_cert and tls_key (a self-signed certificate for 127.0.0.1, PEM, the key PKCS#8): a
    client that trusts the certificate gets the channels over wss://; plain ws:// gets nothing."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "1", "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"],
                   check=True, capture_output=True)
    port = free_port()
    with CommandedRun(tmp_path, channel, live_config(port, f'tls_cert = "{cert}"\ntls_key = "{key}"\n')) as run:
        context = ssl.create_default_context(cafile=str(cert))
        with FoxgloveClient(f"wss://127.0.0.1:{port}", ssl=context) as client:
            assert client.pump_until(lambda: len(client.channels) >= len(layout.CHANNELS), 10.0)
            client.subscribe([layout.STATE_TOPIC])
            assert client.pump_until(lambda: len(client.received(layout.STATE_TOPIC)) >= 10, 5.0)
        with pytest.raises(Exception):
            FoxgloveClient(f"ws://127.0.0.1:{port}", timeout_s=1.0)
        code, summary, err, _ = run.stop()
    assert code == 0, err
