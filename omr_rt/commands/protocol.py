"""The command wire format: one JSON object per line, answered by one JSON object per line.

Requests (``id``, any JSON value, is echoed in the answer; ``source`` names the sender in the log)::

  {"cmd": "velocity", "vx": 0.1, "vy": 0.0, "wz": 0.0, "frame": "body"}   m/s, m/s, rad/s; "body" | "world"
  {"cmd": "goal", "x": 1.0, "y": 0.5, "phi": 0.0, "relative": false}      m, m, rad, odometry frame
  {"cmd": "path", "waypoints": [[x, y, phi], ...]}                        or [[t, x, y, phi], ...], t in s
  {"cmd": "trajectory", "name": "circle"}                                 a built-in, as configured
  {"cmd": "stop"}  {"cmd": "hold"}  {"cmd": "arm"}  {"cmd": "disarm"}
  {"cmd": "set-pose", "x": 0.0, "y": 0.0, "phi": 0.0}                     the odometry frame moves
  {"cmd": "clear-fault"}  {"cmd": "estop"}  {"cmd": "status"}
  {"cmd": "set-parameter", "controller": {"kp": [25, 25, 25], "upper_bounds": [0.25, 0.25, 0.3]}}
      new values of [controller] keys (PARAMETERS), checked as the config file is and, for the
      bounds, against condition (14) for the reference that runs; applied at a tick boundary

Answers: ``{"ok": {...}}`` or ``{"error": "one line"}``. A refused command
changes nothing. :func:`parse` is what the server runs on a line;
:func:`pack`/:func:`unpack` carry an accepted command to the loop in a
fixed binary layout (``struct`` only: the loop never parses text).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Sequence
from typing import NamedTuple

from ..control.trajectories import NAMES as TRAJECTORY_NAMES
from ..control.waypoints import MAX_WAYPOINTS, check_waypoints
from ..errors import OmrError

MAX_LINE = 1 << 20  # bytes of one request: a long path fits, a runaway stream does not
MAX_SPEED = 100.0  # |v| [m/s, rad/s] a velocity command may ask (the bounds clamp it further)
MAX_COORDINATE = 1e4  # |x|, |y| [m], |phi| [rad] of a goal or a pose
KINDS = ("velocity", "goal", "path", "trajectory", "stop", "hold", "arm", "disarm", "set-pose", "clear-fault",
         "estop", "status", "set-parameter")
_FIELDS = {"velocity": {"vx", "vy", "wz", "frame"}, "goal": {"x", "y", "phi", "relative"}, "path": {"waypoints"},
           "trajectory": {"name"}, "set-pose": {"x", "y", "phi"}, "set-parameter": {"controller"}}
# [controller] keys a set-parameter may change (per axis x, y, phi); the loop gets the six vectors
# of APPLIED, in this order, as the command's rows
PARAMETERS = ("omega_n", "xi", "kp", "kd", "lower_bounds", "upper_bounds", "delta", "lambda")
APPLIED = ("kp", "kd", "lower_bounds", "upper_bounds", "delta", "lambda")
_COMMON = {"cmd", "id", "source"}


class CommandError(OmrError):
    """A request the daemon refuses: the answer's one line."""

    exit_code = 2


class Command(NamedTuple):
    kind: str
    values: tuple = ()  # velocity: vx, vy, wz; goal, set-pose: x, y, phi; trajectory: its index in NAMES
    flag: bool = False  # velocity: body frame; goal: relative; path: timed
    waypoints: tuple = ()  # path: (x, y, phi) or (t, x, y, phi) rows; set-parameter: the APPLIED vectors


def _number(request: dict, key: str, limit: float, default=None) -> float:
    value = request.get(key, default)
    if value is None:
        raise CommandError(f"{request['cmd']} needs {key}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CommandError(f"{request['cmd']}: {key} must be a finite number, got {value!r}")
    if abs(value) > limit:
        raise CommandError(f"{request['cmd']}: |{key}| must be at most {limit:g}, got {value:g}")
    return float(value)


def parse(line: bytes | str) -> tuple[Command, dict]:
    """(the command, the request object) of one request line; CommandError if it is refused."""
    if len(line) > MAX_LINE:
        raise CommandError(f"a request is at most {MAX_LINE} bytes")
    try:
        request = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CommandError(f"not a JSON object: {exc}") from None
    if not isinstance(request, dict):
        raise CommandError("a request is one JSON object, e.g. {\"cmd\": \"status\"}")
    kind = request.get("cmd")
    if kind not in KINDS:
        raise CommandError(f"unknown command {kind!r} (known: {', '.join(KINDS)})")
    unknown = set(request) - _COMMON - _FIELDS.get(kind, set())
    if unknown:
        raise CommandError(f"{kind}: unknown field {sorted(unknown)[0]!r}")
    if kind == "velocity":
        frame = request.get("frame", "body")
        if frame not in ("body", "world"):
            raise CommandError(f"velocity: frame must be body or world, got {frame!r}")
        values = tuple(_number(request, key, MAX_SPEED, 0.0) for key in ("vx", "vy", "wz"))
        return Command(kind, values, frame == "body"), request
    if kind in ("goal", "set-pose"):
        values = tuple(_number(request, key, MAX_COORDINATE) for key in ("x", "y", "phi"))
        relative = request.get("relative", False)
        if not isinstance(relative, bool):
            raise CommandError(f"goal: relative must be true or false, got {relative!r}")
        return Command(kind, values, relative), request
    if kind == "path":
        rows = request.get("waypoints")
        if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
            raise CommandError("path needs waypoints: a list of [x, y, phi] or [t, x, y, phi] lists")
        try:
            timed, points = check_waypoints(rows, lambda k: "path" if k is None else f"path: waypoint {k + 1}")
        except OmrError as exc:
            raise CommandError(str(exc)) from None
        for point in points:
            if any(abs(v) > MAX_COORDINATE for v in point[-3:]):
                raise CommandError(f"path: coordinates must be at most {MAX_COORDINATE:g} in size")
        return Command(kind, (), timed, tuple(points)), request
    if kind == "trajectory":
        name = request.get("name")
        if name not in TRAJECTORY_NAMES:
            raise CommandError(f"trajectory: name must be one of {', '.join(TRAJECTORY_NAMES)}; got {name!r}")
        return Command(kind, (float(TRAJECTORY_NAMES.index(name)),)), request
    if kind == "set-parameter":
        parameters_of(request)
    return Command(kind), request


def parameters_of(request: dict) -> dict[str, tuple]:
    """The [controller] values of a set-parameter request, shape-checked (the server checks the rest)."""
    values = request.get("controller")
    if not isinstance(values, dict) or not values:
        raise CommandError("set-parameter needs controller: an object of [controller] keys, "
                           f"e.g. {{\"kp\": [25, 25, 25]}} (keys: {', '.join(PARAMETERS)})")
    out = {}
    for key, value in values.items():
        if key not in PARAMETERS:
            raise CommandError(f"set-parameter: {key!r} is not a [controller] key that can be set "
                               f"(keys: {', '.join(PARAMETERS)})")
        if not isinstance(value, list) or len(value) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise CommandError(f"set-parameter: {key} must be a list of three finite numbers (x, y, phi), "
                               f"got {value!r}")
        out[key] = tuple(float(v) for v in value)
    return out


def answer(result=None, error: str | None = None, request_id=None) -> bytes:
    reply = {"error": error} if error is not None else {"ok": result if result is not None else {}}
    if request_id is not None:
        reply["id"] = request_id
    return json.dumps(reply, allow_nan=False).encode() + b"\n"


# -- to the loop: struct only ---------------------------------------------------------------

_HEAD = struct.Struct("<BB3dI")  # kind, flag, three values, waypoint count
_POINT = struct.Struct("<4d")


def pack(command: Command) -> bytes:
    values = tuple(command.values) + (0.0,) * (3 - len(command.values))
    head = _HEAD.pack(KINDS.index(command.kind), command.flag, *values, len(command.waypoints))
    rows = b"".join(_POINT.pack(*((0.0,) * (4 - len(p)) + tuple(p))) for p in command.waypoints)
    return head + rows


def unpack(data: bytes) -> Command:
    """The loop's side: struct, no text. Real-time safe for commands without waypoints."""
    kind, flag, a, b, c, count = _HEAD.unpack_from(data)
    name = KINDS[kind]
    if name == "set-parameter":
        return Command(name, (), False, tuple(row[1:] for row in _POINT.iter_unpack(data[_HEAD.size:])))
    if name == "path":
        rows = bytes(data[_HEAD.size:])  # one copy; a row is unpacked when the motion reaches it
        return Command(name, (), bool(flag), PackedRows(rows, min(count, MAX_WAYPOINTS), bool(flag)))
    return Command(name, (a, b, c), bool(flag))


class PackedRows(Sequence):
    """A path's waypoints as :func:`pack` packed them: (t, x, y, phi) rows, or (x, y, phi) where
    not ``timed``, each unpacked when it is read. Unpacking a path of MAX_WAYPOINTS at once took
    1.5-2.5 ms of the tick that received it. Equal to any sequence of the same rows."""

    __slots__ = ("_data", "_count", "_timed")

    def __init__(self, data: bytes, count: int, timed: bool):
        self._data, self._timed = data, timed
        self._count = min(count, len(data) // _POINT.size)

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, k):
        if k < 0:
            k += self._count
        if not 0 <= k < self._count:
            raise IndexError("waypoint index out of range")
        row = _POINT.unpack_from(self._data, k * _POINT.size)
        return row if self._timed else row[1:]

    def __eq__(self, other) -> bool:
        return (isinstance(other, Sequence) and len(self) == len(other)
                and all(a == tuple(b) for a, b in zip(self, other)))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"PackedRows({self._count} {'timed ' if self._timed else ''}waypoints)"


# -- the loop's state, for status: from the loop to the server -------------------------------

STATES = ("STARTING", "DISARMED", "ARMING", "HOLD", "RUNNING", "STOPPING", "FAULT", "FINISHED", "ERROR", "PREFLIGHT",
          "REFUSED")
SOURCES = ("none", "hold", "trajectory", "approach", "velocity", "goal", "path", "stop")
_STATUS = struct.Struct("<BB16d3Q")  # state, source, target, pose, velocity, reference pose, reference velocity,
# control time, ticks, deadline misses, send errors; then the fault's text (UTF-8)
_NONE = (math.nan,) * 3


class Status(NamedTuple):
    state: str
    source: str
    target: tuple | None
    pose: tuple
    velocity: tuple
    reference_pose: tuple
    reference_velocity: tuple
    t: float
    ticks: int
    deadline_misses: int
    send_errors: int
    fault: str | None


def pack_status(status: Status) -> bytes:
    """Real-time safe: one struct pack."""
    return _STATUS.pack(STATES.index(status.state), SOURCES.index(status.source), *(status.target or _NONE),
                        *status.pose, *status.velocity, *status.reference_pose, *status.reference_velocity,
                        status.t, status.ticks, status.deadline_misses, status.send_errors) + \
        (status.fault or "").encode()


def unpack_status(data: bytes) -> Status:
    v = _STATUS.unpack_from(data)
    target = tuple(v[2:5])
    fault = data[_STATUS.size:].decode(errors="replace")
    return Status(STATES[v[0]], SOURCES[v[1]], None if math.isnan(target[0]) else target, v[5:8], v[8:11],
                  v[11:14], v[14:17], v[17], v[18], v[19], v[20], fault or None)
