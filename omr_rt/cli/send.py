"""``omr-rt send COMMAND ...``: one command to the running daemon, its answer printed."""

from __future__ import annotations

import json
from pathlib import Path

from ..client import Client
from ..commands.server import socket_path
from ..config.schema import TRAJECTORY_NAMES
from ..control.waypoints import parse_waypoints
from ..errors import ConfigError, TrajectoryError
from .common import finite_float, load_config, print_json


def add_socket_arguments(parser) -> None:
    parser.add_argument("--socket", metavar="PATH", help="the daemon's command socket")
    parser.add_argument("--config", metavar="FILE", help="the daemon's config, for its [commands] socket")


def connect(args, source: str) -> Client:
    path = Path(args.socket) if args.socket else socket_path(load_config(args).commands.socket)
    return Client(path, source=source)


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("send", help="send a command to the running daemon")
    add_socket_arguments(p)
    p.add_argument("--json", action="store_true", help="print the answer as JSON")
    commands = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    v = commands.add_parser("velocity", help="move at VX VY WZ [m/s, m/s, rad/s] for [commands] timeout_s")
    for name in ("vx", "vy", "wz"):
        v.add_argument(name, type=finite_float)
    v.add_argument("--frame", choices=("body", "world"), default="body")
    g = commands.add_parser("goal", help="go to X Y PHI [m, m, rad] and hold")
    for name in ("x", "y", "phi"):
        g.add_argument(name, type=finite_float)
    g.add_argument("--relative", action="store_true", help="from where the robot is, in its body frame")
    s = commands.add_parser("set-pose", help="the robot's present pose is X Y PHI from now on")
    for name in ("x", "y", "phi"):
        s.add_argument(name, type=finite_float)
    f = commands.add_parser("path", help="follow the waypoints of FILE (CSV t,x,y,phi or x,y,phi, or JSON)")
    f.add_argument("file", metavar="FILE")
    t = commands.add_parser("trajectory", help="run a built-in trajectory, as configured")
    t.add_argument("name", choices=TRAJECTORY_NAMES)
    k = commands.add_parser("set-parameter", help="new [controller] values, live: KEY X Y PHI ... (kp, kd, "
                                                  "omega_n, xi, lower_bounds, upper_bounds, delta, lambda)")
    k.add_argument("values", nargs="+", metavar="KEY X Y PHI")
    for name, text in (("stop", "decelerate to rest and hold"), ("hold", "hold where it is"), ("arm", "arm and hold"),
                       ("disarm", "stop to rest, then disarm"), ("clear-fault", "clear a latched FAULT"),
                       ("estop", "Estop every board: an immediate stop, latched")):
        commands.add_parser(name, help=text)
    p.set_defaults(func=run)


def request_of(args) -> tuple[str, dict]:
    kind = args.command
    if kind == "velocity":
        return kind, {"vx": args.vx, "vy": args.vy, "wz": args.wz, "frame": args.frame}
    if kind in ("goal", "set-pose"):
        fields = {"x": args.x, "y": args.y, "phi": args.phi}
        return kind, fields | ({"relative": True} if kind == "goal" and args.relative else {})
    if kind == "path":
        try:
            text = Path(args.file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read {args.file}: {getattr(exc, 'strerror', None) or exc}") from None
        try:
            _, points = parse_waypoints(text, args.file)
        except TrajectoryError as exc:
            raise ConfigError(str(exc)) from None
        return kind, {"waypoints": [list(p) for p in points]}
    if kind == "trajectory":
        return kind, {"name": args.name}
    if kind == "set-parameter":
        return kind, {"controller": controller_values(args.values)}
    return kind, {}


def controller_values(tokens: list[str]) -> dict[str, list[float]]:
    """KEY X Y PHI [KEY X Y PHI ...] -> {KEY: [X, Y, PHI]}; the daemon checks the keys and values."""
    if len(tokens) % 4:
        raise ConfigError("set-parameter takes KEY X Y PHI groups, e.g. set-parameter kp 30 30 30")
    out = {}
    for k in range(0, len(tokens), 4):
        try:
            out[tokens[k]] = [finite_float(v) for v in tokens[k + 1:k + 4]]
        except Exception as exc:
            raise ConfigError(f"set-parameter {tokens[k]}: {exc}") from None
    return out


def run(args) -> int:
    kind, fields = request_of(args)
    with connect(args, "omr-rt send") as client:
        result = client.request(kind, **fields)
    if args.json:
        print_json({"ok": result})
    else:
        print(f"ok: {json.dumps(result)}")
    return 0
