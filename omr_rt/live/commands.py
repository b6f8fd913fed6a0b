"""Foxglove's Teleop, Parameters and Service Call panels, as a client of the daemon's command socket.

The live server is one more client of the command socket (the wire format of
:mod:`omr_rt.commands.protocol`, through :class:`omr_rt.client.Client`): the
daemon's own shaping, deadman timeout, state checks, rate limits, refusals
and log (``/omr/commands``, source ``live``) apply to what comes from here.

- Client publish, with ``[live] accept_commands``: ``/omr/cmd_vel`` (JSON,
  the fields of ``geometry_msgs/Twist``, which the Teleop panel publishes):
  ``linear.x``, ``linear.y`` [m/s], ``angular.z`` [rad/s] -> a body-frame
  velocity; ``/omr/goal`` (``geometry_msgs/PoseStamped`` fields, the 3D
  panel's pose tool) -> a goal in the odometry frame, the heading from the
  quaternion. Any other channel, or encoding, is refused and counted, and so
  is a message over :data:`MAX_RATE_HZ` from one client.
- Parameters: ``controller.kp``, ``controller.kd``, ``controller.lower_bounds``,
  ``controller.upper_bounds``, ``controller.delta``, ``controller.lambda``
  (three numbers each: x, y, phi), read from the daemon's status and set by a
  ``set-parameter`` command; a refused value is answered with the values in
  force and an error status carrying the daemon's reason.
- Services ``arm``, ``stop``, ``estop``, ``clear_fault`` (with
  ``accept_commands``) and ``status``: JSON, the daemon's answer back, or the
  call fails with its refusal.

The SDK calls these from its own threads; one request at a time goes to the
socket (a lock), a dead daemon is a refusal, not an exception in the SDK.
"""

from __future__ import annotations

import json
import math
import threading
import time

from foxglove.websocket import (Capability, Parameter, ParameterType, Service, ServiceSchema, ServerListener,
                                StatusLevel)

from ..client import Client, ClientError
from ..commands.protocol import APPLIED, CommandError

CMD_VEL_TOPIC, GOAL_TOPIC = "/omr/cmd_vel", "/omr/goal"
PUBLISHED = (CMD_VEL_TOPIC, GOAL_TOPIC)
PARAMETER_PREFIX = "controller."
PARAMETER_KEYS = APPLIED  # what set-parameter applies, as the command path names it
ACTIONS = {"arm": "arm", "stop": "stop", "estop": "estop", "clear_fault": "clear-fault"}
MAX_RATE_HZ = 50.0  # messages a second one client may publish; Teleop sends 10-20
STATUS_EVERY_S = 1.0  # the same refusal is told at most this often


class Commander:
    """The command socket, shared by the SDK's threads: one request at a time, reconnected on demand."""

    def __init__(self, path):
        self.path = path
        self.lock = threading.Lock()
        self._client: Client | None = None

    def request(self, cmd: str, **fields) -> dict:
        """The daemon's ``ok`` answer; CommandError with its refusal (or with why it cannot be reached)."""
        with self.lock:
            for attempt in (0, 1):
                try:
                    if self._client is None:
                        self._client = Client(self.path, timeout_s=2.0, source="live")
                    return self._client.request(cmd, **fields)
                except ClientError as exc:
                    if self._client is not None:
                        self._client.close()
                        self._client = None
                    if attempt:
                        raise CommandError(str(exc)) from None

    def close(self) -> None:
        with self.lock:
            if self._client is not None:
                self._client.close()
                self._client = None


def _number(obj, *path) -> float:
    for key in path:
        obj = obj.get(key, 0.0) if isinstance(obj, dict) else None
    if isinstance(obj, bool) or not isinstance(obj, (int, float)):
        raise CommandError(f"{'.'.join(path)} must be a number, got {obj!r}")
    return float(obj)


def twist_command(message: dict) -> dict:
    """geometry_msgs/Twist fields -> a body-frame velocity request (missing fields are 0)."""
    return {"vx": _number(message, "linear", "x"), "vy": _number(message, "linear", "y"),
            "wz": _number(message, "angular", "z"), "frame": "body"}


def pose_command(message: dict) -> dict:
    """geometry_msgs/PoseStamped fields -> a goal request: x, y [m] and the heading [rad] about z."""
    pose = message.get("pose", message)
    qx, qy, qz, qw = (_number(pose, "orientation", k) for k in ("x", "y", "z", "w"))
    if qx == qy == qz == qw == 0.0:
        qw = 1.0  # no orientation given: heading 0
    heading = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return {"x": _number(pose, "position", "x"), "y": _number(pose, "position", "y"), "phi": heading,
            "relative": False}


def parameters(controller: dict) -> list[Parameter]:
    return [Parameter(PARAMETER_PREFIX + key, value=[float(v) for v in controller[key]],
                      type=ParameterType.Float64Array) for key in PARAMETER_KEYS]


class Listener(ServerListener):
    """The SDK's callbacks: client publish, parameters; ``counts`` is the live server's counters."""

    def __init__(self, commander: Commander, accept_commands: bool, counts: dict):
        self.commander, self.accept, self.counts = commander, accept_commands, counts
        self.server = None  # set once started: for status messages
        self.channels: dict[tuple[int, int], str] = {}
        self.tokens: dict[int, tuple[float, float]] = {}
        self.told: dict[str, float] = {}
        self.watching: dict[int, set] = {}  # client id -> the channels it subscribed to
        self.parameter_subscriptions: set[str] = set()
        self.published_values: dict = {}

    def tell(self, text: str, level=StatusLevel.Warning) -> None:
        """A status line to the clients, the same one at most every STATUS_EVERY_S."""
        now = time.monotonic()
        if self.server is not None and now - self.told.get(text, -1e9) >= STATUS_EVERY_S:
            self.told[text] = now
            self.server.publish_status(text, level)

    # -- subscriptions: who is watching, for the counters --------------------------------------

    def on_subscribe(self, client, channel) -> None:
        self.watching.setdefault(client.id, set()).add(channel.id)
        self.counts["clients"] = len(self.watching)

    def on_unsubscribe(self, client, channel) -> None:
        channels = self.watching.get(client.id, set())
        channels.discard(channel.id)
        if not channels:
            self.watching.pop(client.id, None)
        self.counts["clients"] = len(self.watching)

    # -- client publish -----------------------------------------------------------------------

    def on_client_advertise(self, client, channel) -> None:
        if channel.topic in PUBLISHED and channel.encoding == "json":
            self.channels[(client.id, channel.id)] = channel.topic
            return
        self.counts["refused_channels"] += 1
        self.tell(f"omr-rt: refused client channel {channel.topic} ({channel.encoding}): clients may publish "
                  f"{' and '.join(PUBLISHED)}, JSON")

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.channels.pop((client.id, client_channel_id), None)

    def _take_token(self, client_id: int) -> bool:
        now = time.monotonic()
        tokens, then = self.tokens.get(client_id, (MAX_RATE_HZ / 5, now))
        tokens = min(MAX_RATE_HZ / 5, tokens + (now - then) * MAX_RATE_HZ)
        ok = tokens >= 1.0
        self.tokens[client_id] = (tokens - 1.0 if ok else tokens, now)
        return ok

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        counts = self.counts
        counts["client_messages"] += 1
        topic = self.channels.get((client.id, client_channel_id))
        if topic is None:
            counts["refused"] += 1
            return
        if not self._take_token(client.id):
            counts["rate_limited"] += 1
            return
        try:
            try:
                message = json.loads(data)
            except (ValueError, UnicodeDecodeError):
                raise CommandError(f"{topic}: not JSON") from None
            if not isinstance(message, dict):
                raise CommandError(f"{topic}: a JSON object, the fields of "
                                   f"{'geometry_msgs/Twist' if topic == CMD_VEL_TOPIC else 'geometry_msgs/PoseStamped'}")
            if topic == CMD_VEL_TOPIC:
                self.commander.request("velocity", **twist_command(message))
            else:
                self.commander.request("goal", **pose_command(message))
            counts["forwarded"] += 1
        except CommandError as exc:
            counts["refused"] += 1
            self.tell(f"omr-rt: {exc}")

    # -- parameters ------------------------------------------------------------------------------

    def _current(self) -> list[Parameter]:
        try:
            return parameters(self.commander.request("status")["controller"])
        except CommandError as exc:
            self.tell(f"omr-rt: parameters: {exc}", StatusLevel.Error)
            return []

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        self.parameter_subscriptions.update(param_names)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        self.parameter_subscriptions.difference_update(param_names)

    def publish_parameters(self) -> None:
        """Values changed elsewhere (``omr-rt send set-parameter``, another client) to the panels that
        subscribed to them; called once a second from the server's main loop."""
        if not self.parameter_subscriptions or self.server is None:
            return
        current = {p.name: p for p in self._current() if p.name in self.parameter_subscriptions}
        values = {name: p.get_value() for name, p in current.items()}
        if current and values != self.published_values:
            self.published_values = values
            self.server.publish_parameter_values(list(current.values()))

    def on_get_parameters(self, client, param_names: list[str], request_id=None) -> list[Parameter]:
        current = self._current()
        return [p for p in current if not param_names or p.name in param_names]

    def on_set_parameters(self, client, parameters_: list[Parameter], request_id=None) -> list[Parameter]:
        if not self.accept:
            self.tell("omr-rt: parameters are read-only here ([live] accept_commands = false)", StatusLevel.Error)
            return self._current()
        changes = {}
        for p in parameters_:
            key = p.name[len(PARAMETER_PREFIX):] if p.name.startswith(PARAMETER_PREFIX) else None
            if key not in PARAMETER_KEYS:
                self.tell(f"omr-rt: no parameter {p.name!r} (known: "
                          f"{', '.join(PARAMETER_PREFIX + k for k in PARAMETER_KEYS)})", StatusLevel.Error)
                return self._current()
            changes[key] = p.get_value()
        try:
            self.commander.request("set-parameter", controller=changes)
        except CommandError as exc:
            self.counts["refused"] += 1
            self.tell(f"omr-rt: {exc}", StatusLevel.Error)
        return self._current()


def services(commander: Commander, accept_commands: bool) -> list[Service]:
    """``status`` always; the actions with accept_commands. A refusal fails the call with its line."""

    def handler(cmd: str):
        def call(request) -> bytes:
            try:
                return json.dumps(commander.request(cmd)).encode()
            except CommandError as exc:
                raise RuntimeError(str(exc)) from None
        return call

    names = {"status": "status", **(ACTIONS if accept_commands else {})}
    return [Service(name=name, schema=ServiceSchema(name=f"omr_rt/{name}"), handler=handler(cmd))
            for name, cmd in names.items()]


def capabilities(accept_commands: bool) -> list:
    out = [Capability.Parameters, Capability.Services]
    return out + [Capability.ClientPublish] if accept_commands else out
