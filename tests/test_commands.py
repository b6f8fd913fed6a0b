"""The command wire format and the server's judgement, in-process; the CLI's answers over a real socket."""

import json
import socket
import struct

import pytest

from omr_rt import config as config_mod
from omr_rt.commands import protocol
from omr_rt.commands.protocol import CommandError, Status, pack, parse, unpack
from omr_rt.commands.server import TO_LOG, TO_LOOP, Server, refusal, socket_path


@pytest.mark.parametrize("line, message", [
    (b"{", "not a JSON object"),
    (b"[1, 2]", "one JSON object"),
    (b'{"cmd": "fly"}', "unknown command 'fly'"),
    (b'{"cmd": "velocity", "vx": NaN}', "vx must be a finite number"),
    (b'{"cmd": "velocity", "vx": 1e9}', "|vx| must be at most 100"),
    (b'{"cmd": "velocity", "vx": "fast"}', "vx must be a finite number"),
    (b'{"cmd": "velocity", "frame": "moon"}', "frame must be body or world"),
    (b'{"cmd": "velocity", "vq": 1}', "unknown field 'vq'"),
    (b'{"cmd": "goal", "x": 1, "y": 2}', "goal needs phi"),
    (b'{"cmd": "goal", "x": 1, "y": 2, "phi": 0, "relative": 1}', "relative must be true or false"),
    (b'{"cmd": "path", "waypoints": [[1, 2]]}', "waypoint 1: a waypoint is x,y,phi or t,x,y,phi"),
    (b'{"cmd": "path", "waypoints": [[1, 0, 0, 0], [0.5, 1, 0, 0]]}', "waypoint 2: times must be >= 0 and increasing"),
    (b'{"cmd": "trajectory", "name": "spiral"}', "name must be one of daisy"),
])
def test_a_bad_request_is_refused_in_one_line(line, message):
    with pytest.raises(CommandError, match=message.replace("|", r"\|").replace("(", r"\(")) as err:
        parse(line)
    assert "\n" not in str(err.value)


def test_packed_commands_come_out_as_they_went_in():
    for line in (b'{"cmd": "velocity", "vx": 5, "vy": -0.1, "wz": 0.2, "frame": "world"}',
                 b'{"cmd": "goal", "x": 1, "y": 0.5, "phi": -1, "relative": true}',
                 b'{"cmd": "path", "waypoints": [[0, 1, 2], [3, 4, 5]]}',
                 b'{"cmd": "path", "waypoints": [[0.5, 0, 1, 2], [2, 3, 4, 5]]}',
                 b'{"cmd": "trajectory", "name": "circle"}', b'{"cmd": "estop"}', b'{"cmd": "set-pose", "x": 1, '
                 b'"y": 2, "phi": 3}'):
        command, _ = parse(line)
        back = unpack(pack(command))
        assert (back.kind, back.flag, back.waypoints) == (command.kind, command.flag, command.waypoints)
        assert back.values[:len(command.values)] == command.values


def test_status_round_trip_with_and_without_a_target_and_a_fault():
    s = Status("FAULT", "goal", (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (0, 0, 0), (1, 1, 1), (0, 0, 0), 4.5, 4500, 3, 1,
               "encoder data of node 1 is 120.0 ms old")
    assert protocol.unpack_status(protocol.pack_status(s)) == s
    bare = s._replace(state="HOLD", source="hold", target=None, fault=None)
    assert protocol.unpack_status(protocol.pack_status(bare)) == bare


def test_what_the_state_allows():
    status = Status("DISARMED", "none", None, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), 0.0, 0, 0, 0, None)
    assert "not armed (state DISARMED); send arm first" in refusal("velocity", status, False)
    assert refusal("arm", status, False) is None and refusal("estop", status, False) is None
    hold = status._replace(state="HOLD")
    assert refusal("goal", hold, False) is None and refusal("set-pose", hold, False) is None
    assert "only when disarmed" in refusal("arm", hold, False)
    assert "only while holding" in refusal("set-pose", hold._replace(state="RUNNING"), False)
    fault = status._replace(state="FAULT", fault="estop requested")
    assert refusal("clear-fault", fault, True) is None
    assert "on_fault = \"exit\"" in refusal("clear-fault", fault, False)
    assert "no latched fault" in refusal("clear-fault", hold, True)
    assert "not armed (state STARTING)" in refusal("hold", None, False)


class FakeClient:
    def __init__(self, rate_hz=1000.0):
        from omr_rt.commands.server import _Client

        a, self.peer_end = socket.socketpair()
        self.client = _Client(a, rate_hz)


@pytest.fixture
def server():
    loop_end, server_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    loop_end.setblocking(False)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv = Server(listener, server_end, config_mod.from_dict({}))
    srv.status = Status("HOLD", "hold", (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), 1.0, 1000, 0, 0, None)
    yield srv, loop_end
    for s in (loop_end, server_end, listener):
        s.close()


def drain(sock):
    out = []
    while True:
        try:
            out.append(sock.recv(1 << 20))
        except BlockingIOError:
            return out


def test_an_accepted_command_reaches_the_loop_packed_and_both_are_logged(server):
    srv, loop = server
    fake = FakeClient()
    reply = json.loads(srv.handle(fake.client, b'{"cmd": "goal", "x": 1, "y": 0, "phi": 0, "id": 7}'))
    assert reply == {"ok": {"accepted": "goal"}, "id": 7}
    got = drain(loop)
    assert [g[:1] for g in got] == [TO_LOOP, TO_LOG]
    assert unpack(got[0][1:]).values == (1.0, 0.0, 0.0)
    entry = json.loads(got[1][1:])
    assert json.loads(entry["command"])["cmd"] == "goal" and json.loads(entry["answer"])["id"] == 7
    assert srv.counts == {"accepted": 1, "refused": 0, "rate_limited": 0}


def test_a_refused_command_sends_nothing_to_the_loop_but_is_logged(server):
    srv, loop = server
    fake = FakeClient()
    reply = json.loads(srv.handle(fake.client, b'{"cmd": "arm"}'))
    assert reply["error"] == "arm: only when disarmed (state HOLD)"
    assert [g[:1] for g in drain(loop)] == [TO_LOG]
    reply = json.loads(srv.handle(fake.client, b"not json"))
    assert reply["error"].startswith("not a JSON object")
    assert [g[:1] for g in drain(loop)] == [TO_LOG]
    assert srv.counts["refused"] == 2 and srv.counts["accepted"] == 0


def test_a_flood_is_rate_limited_and_counted(server):
    srv, loop = server
    fake = FakeClient(rate_hz=100.0)
    replies = [json.loads(srv.handle(fake.client, b'{"cmd": "hold"}')) for _ in range(200)]
    accepted = sum("ok" in r for r in replies)
    assert 20 <= accepted <= 25  # the burst of a fifth of a second, and what refilled meanwhile
    assert srv.counts["rate_limited"] == 200 - accepted
    assert all("rate limited: at most 100 commands a second" == r["error"] for r in replies if "error" in r)
    assert sum(g[:1] == TO_LOOP for g in drain(loop)) == accepted


def test_status_is_answered_from_the_loops_last_state(server):
    srv, _ = server
    reply = json.loads(srv.handle(FakeClient().client, b'{"cmd": "status"}'))["ok"]
    assert reply["state"] == "HOLD" and reply["ticks"] == 1000 and reply["lower_bounds"] == [-0.2, -0.2, -0.35]
    assert set(reply) >= {"state", "source", "target", "pose", "velocity", "reference_pose", "reference_velocity",
                          "lower_bounds", "upper_bounds", "ticks", "deadline_misses", "send_errors", "fault"}


def test_the_socket_is_found_as_systemd_and_the_config_say(tmp_path):
    assert socket_path("/x/y.sock", {}) == tmp_path.__class__("/x/y.sock")
    assert str(socket_path("", {"RUNTIME_DIRECTORY": "/run/omr-rt"})) == "/run/omr-rt/cmd.sock"
    assert str(socket_path("", {"XDG_RUNTIME_DIR": "/run/user/1000"})) == "/run/user/1000/omr-rt/cmd.sock"


def test_the_cli_says_in_one_line_when_no_daemon_listens(cli, tmp_path):
    result = cli("send", "--socket", str(tmp_path / "none.sock"), "stop")
    assert result.returncode == 1 and result.stderr.count("\n") == 1 and "cannot reach the daemon" in result.stderr
    result = cli("send", "--socket", str(tmp_path / "none.sock"), "velocity", "1", "nan", "0")
    assert result.returncode == 2 and "must be a finite number" in result.stderr


def test_a_path_file_is_refused_with_its_line(cli, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,phi\n0,0,0,0\n1,0.5,x,0\n")
    result = cli("send", "--socket", str(tmp_path / "none.sock"), "path", str(bad))
    assert result.returncode == 2 and f"{bad}: line 3: not numbers" in result.stderr


def test_a_path_of_the_most_waypoints_reaches_the_loop_whole(server):
    """A path of MAX_WAYPOINTS is one message of 320 kB to the loop, more than a socket's default
    send buffer: the server sizes its link for it (it used to fail there and end the server)."""
    from omr_rt.control.waypoints import MAX_WAYPOINTS

    srv, loop = server
    rows = [[0.001 * k, 0.0, 0.0] for k in range(MAX_WAYPOINTS)]
    reply = json.loads(srv.handle(FakeClient().client, json.dumps({"cmd": "path", "waypoints": rows}).encode()))
    assert reply == {"ok": {"accepted": "path"}}
    got = drain(loop)
    assert [g[:1] for g in got] == [TO_LOOP, TO_LOG]
    waypoints = unpack(got[0][1:]).waypoints
    assert len(waypoints) == MAX_WAYPOINTS and waypoints[-1] == (0.001 * (MAX_WAYPOINTS - 1), 0.0, 0.0)
