"""The command server: a process of its own that owns the Unix socket and speaks to clients.

The daemon forks it before its real-time set-up (it must not inherit SCHED_FIFO
or the loop's CPU). It accepts stream connections on the socket (mode 0660,
the ``[commands] group`` where that group exists), reads one JSON request per
line, refuses with one line what is malformed, unknown, out of range, not
possible in the daemon's present state or over a client's rate, and hands
what it accepts to the loop through a socketpair, packed
(:func:`~omr_rt.commands.protocol.pack`). The loop sends its state back
(:class:`~omr_rt.commands.protocol.Status`) a few times a second, which answers
``status`` and the state checks. Every request and its answer goes to the log
through the loop (``/omr/commands``). It ignores SIGINT and SIGTERM, and ends
when the daemon closes its end.
"""

from __future__ import annotations

import grp
import json
import os
import selectors
import signal
import socket
import struct
import sys
import time
from pathlib import Path

from ..control.trajectories import NAMES as TRAJECTORY_NAMES
from ..errors import ConfigError
from .parameters import Tuning, controller_values
from .protocol import Command, CommandError, Status, answer, pack, parameters_of, parse, unpack_status
from .references import Placements, References

TO_LOOP, TO_LOG = b"C", b"L"
MOVING = ("velocity", "goal", "path", "trajectory", "stop", "hold")
ARMED = ("HOLD", "RUNNING")


def socket_path(configured: str, environ=os.environ) -> Path:
    """``[commands] socket``, or $RUNTIME_DIRECTORY/cmd.sock, $XDG_RUNTIME_DIR/omr-rt/cmd.sock,
    /tmp/omr-rt-<uid>/cmd.sock."""
    if configured:
        return Path(configured)
    if environ.get("RUNTIME_DIRECTORY"):
        return Path(environ["RUNTIME_DIRECTORY"].split(":")[0]) / "cmd.sock"
    if environ.get("XDG_RUNTIME_DIR"):
        return Path(environ["XDG_RUNTIME_DIR"]) / "omr-rt" / "cmd.sock"
    return Path(f"/tmp/omr-rt-{os.getuid()}") / "cmd.sock"


def open_listener(path: Path, group: str) -> socket.socket:
    """Bind the command socket; a stale file is replaced, a live daemon's is not."""
    try:
        path.parent.mkdir(mode=0o750, parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"[commands] socket: cannot create {path.parent}: {exc.strerror}") from exc
    if path.exists():
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
            raise ConfigError(f"[commands] socket {path}: another daemon is listening there")
        except (ConnectionRefusedError, FileNotFoundError):
            path.unlink(missing_ok=True)  # left by a daemon that died
        except OSError as exc:
            raise ConfigError(f"[commands] socket {path}: {exc.strerror}") from exc
        finally:
            probe.close()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        listener.bind(str(path))
        os.chmod(path, 0o660)
        listener.listen(16)
    except OSError as exc:
        listener.close()
        raise ConfigError(f"[commands] socket {path}: cannot listen: {exc.strerror}") from exc
    try:
        os.chown(path, -1, grp.getgrnam(group).gr_gid)
    except (KeyError, PermissionError):
        pass  # no such group here, or not ours to give: the owner's group keeps it
    return listener


class _Client:
    def __init__(self, sock: socket.socket, rate_hz: float):
        self.sock = sock
        self.buffer = b""
        self.rate_hz = rate_hz
        self.tokens = max(1.0, rate_hz / 5)  # a burst of a fifth of a second's worth
        self.refilled = time.monotonic()
        try:
            pid, uid, _ = struct.unpack("3i", sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, 12))
            self.peer = f"pid {pid}, uid {uid}"
        except OSError:
            self.peer = "peer unknown"

    def take_token(self) -> bool:
        now = time.monotonic()
        self.tokens = min(max(1.0, self.rate_hz / 5), self.tokens + (now - self.refilled) * self.rate_hz)
        self.refilled = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


def refusal(kind: str, status: Status | None, latching: bool) -> str | None:
    """Why ``kind`` cannot be done in the loop's present state (None: it can)."""
    state = status.state if status else "STARTING"
    if kind in MOVING and state not in ARMED:
        return f"{kind}: the robot is not armed (state {state}){'; send arm first' if state == 'DISARMED' else ''}"
    if kind in ("set-pose", "trajectory") and state != "HOLD":
        return f"{kind}: only while holding at rest (state {state})"
    if kind == "arm" and state != "DISARMED":
        return f"arm: only when disarmed (state {state})"
    if kind == "disarm" and state not in ARMED:
        return f"disarm: not armed (state {state})"
    if kind == "set-parameter" and state not in ("DISARMED", "FAULT") + ARMED:
        return f"set-parameter: not while {state}"
    if kind == "clear-fault" and (state != "FAULT" or not latching):
        return ("clear-fault: no latched fault" if state != "FAULT" else
                "clear-fault: this daemon exits on a FAULT ([daemon] on_fault = \"exit\")")
    return None


class Server:
    def __init__(self, listener: socket.socket, link: socket.socket, config):
        self.listener, self.link, self.config = listener, link, config
        # a packed path of MAX_WAYPOINTS (320 kB) is one SEQPACKET message: more than the default
        # send buffer (208 kB) holds; Linux grants up to twice net.core.wmem_max (416 kB by default)
        link.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        c = config.controller
        self.bounds = (list(c.lower_bounds), list(c.upper_bounds))
        self.latching = config.daemon.on_fault == "latch"
        self.placements = Placements(References(config))
        self.tuning = Tuning(config)
        self.status: Status | None = None
        self.counts = {"accepted": 0, "refused": 0, "rate_limited": 0}
        self.selector = selectors.DefaultSelector()
        self.clients: dict[socket.socket, _Client] = {}

    def status_answer(self) -> dict:
        s = self.status
        body = {"state": s.state if s else "STARTING", "source": s.source if s else "none",
                "target": list(s.target) if s and s.target else None,
                "lower_bounds": self.bounds[0], "upper_bounds": self.bounds[1], "commands": dict(self.counts),
                "controller": controller_values(self.tuning.config.controller)}
        if s:
            body.update(pose=list(s.pose), velocity=list(s.velocity), reference_pose=list(s.reference_pose),
                        reference_velocity=list(s.reference_velocity), t=s.t, ticks=s.ticks,
                        deadline_misses=s.deadline_misses, send_errors=s.send_errors, fault=s.fault)
        else:
            body.update(pose=None, velocity=None, reference_pose=None, reference_velocity=None, t=0.0, ticks=0,
                        deadline_misses=0, send_errors=0, fault=None)
        return body

    def handle(self, client: _Client, line: bytes) -> bytes:
        request = {}
        try:
            if not client.take_token():
                self.counts["rate_limited"] += 1
                raise CommandError(f"rate limited: at most {client.rate_hz:g} commands a second")
            command, request = parse(line)
            if command.kind == "status":
                return answer(self.status_answer(), request_id=request.get("id"))
            why = refusal(command.kind, self.status, self.latching)
            if why:
                raise CommandError(why)
            if command.kind == "trajectory":
                command = self._placed(command)
            tuned = None
            if command.kind == "set-parameter":
                command, *tuned = self.tuning.command(parameters_of(request), self.status)
            try:
                self.link.sendall(TO_LOOP + pack(command))
            except OSError as exc:  # too large for the link (a lowered wmem_max): refused, not the server's end
                raise CommandError(f"{command.kind}: the loop cannot take it ({exc.strerror})") from None
            if tuned:
                self._retuned(*tuned)
            self.counts["accepted"] += 1
            reply = answer({"accepted": command.kind}, request_id=request.get("id"))
        except CommandError as exc:
            self.counts["refused"] += 1
            reply = answer(error=str(exc), request_id=request.get("id") if isinstance(request, dict) else None)
        self._log(client, request or line.decode(errors="replace")[:200], reply)
        return reply

    def _retuned(self, config, references) -> None:
        """A set-parameter handed to the loop: the server's view follows it."""
        self.tuning.config = config
        c = config.controller
        self.bounds = (list(c.lower_bounds), list(c.upper_bounds))
        if references is not None:
            self.placements = Placements(references)

    def _placed(self, command: Command) -> Command:
        """A trajectory command with the heading it will be placed at, once (14) is known to hold there."""
        name = TRAJECTORY_NAMES[int(command.values[0])]
        heading = self.placements.references.placement_heading(self.status.reference_pose)
        why = self.placements.refusal(name, heading)
        if why:
            raise CommandError(why)
        return command._replace(values=(command.values[0], heading, 0.0))

    def _log(self, client: _Client, request, reply: bytes) -> None:
        source = request.get("source", "client") if isinstance(request, dict) else "client"
        entry = {"wall_ns": time.time_ns(), "source": f"{source} ({client.peer})",
                 "command": json.dumps(request) if isinstance(request, dict) else request,
                 "answer": reply.decode().strip()}
        try:
            self.link.sendall(TO_LOG + json.dumps(entry).encode())
        except OSError:
            pass

    def run(self) -> int:
        sel = self.selector
        self.listener.setblocking(False)
        sel.register(self.listener, selectors.EVENT_READ, "accept")
        sel.register(self.link, selectors.EVENT_READ, "link")
        rate = self.config.commands.max_rate_hz
        while True:
            for key, _ in sel.select(timeout=1.0):
                if key.data == "accept":
                    try:
                        conn, _ = self.listener.accept()
                    except BlockingIOError:
                        continue
                    conn.setblocking(False)
                    self.clients[conn] = client = _Client(conn, rate)
                    sel.register(conn, selectors.EVENT_READ, client)
                elif key.data == "link":
                    data = self.link.recv(1 << 16)
                    if not data:
                        return 0  # the daemon is gone
                    self.status = unpack_status(data)
                else:
                    self._read(key.data)

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(1 << 16)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(client)
            return
        client.buffer += data
        while b"\n" in client.buffer:
            line, client.buffer = client.buffer.split(b"\n", 1)
            if line.strip():
                self._reply(client, self.handle(client, line))
        if len(client.buffer) > (1 << 20):
            self._reply(client, answer(error="a request is at most 1048576 bytes"))
            self._drop(client)

    def _reply(self, client: _Client, reply: bytes) -> None:
        try:
            client.sock.setblocking(True)
            client.sock.settimeout(1.0)  # a client that does not read its answers is dropped
            client.sock.sendall(reply)
            client.sock.setblocking(False)
        except OSError:
            self._drop(client)

    def _drop(self, client: _Client) -> None:
        if self.clients.pop(client.sock, None) is not None:
            self.selector.unregister(client.sock)
            client.sock.close()


def server_main(listener: socket.socket, link: socket.socket, config, background_cpus) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        os.sched_setaffinity(0, background_cpus)
    except (OSError, AttributeError):
        pass
    try:
        return Server(listener, link, config).run()
    except OSError as exc:
        print(f"omr-rt: command server: {exc}", file=sys.stderr)
        return 1
    finally:
        path = listener.getsockname()
        listener.close()
        if path:
            Path(path).unlink(missing_ok=True)
