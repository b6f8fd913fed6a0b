"""``omr-rt status [--json] [--watch]``: the running daemon's state, pose, velocity and reference."""

from __future__ import annotations

import time

from .common import print_json
from .send import add_socket_arguments, connect

WATCH_PERIOD_S = 0.5


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("status", help="the running daemon's state")
    add_socket_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--watch", action="store_true", help=f"print it again every {WATCH_PERIOD_S:g} s until Ctrl-C")
    p.set_defaults(func=run)


def _vec(v, unit_digits=3) -> str:
    return "-" if v is None else "[" + ", ".join(f"{x:+.{unit_digits}f}" for x in v) + "]"


def format_status(s: dict) -> str:
    state = s["state"] + (f" (latched: {s['fault']})" if s.get("fault") else "")
    target = _vec(s["target"]) if s.get("target") else "-"
    return "\n".join([
        f"state {state}, source {s['source']}, target {target}",
        f"pose      {_vec(s['pose'])}  velocity  {_vec(s['velocity'])}",
        f"reference {_vec(s['reference_pose'])}  velocity  {_vec(s['reference_velocity'])}",
        f"bounds    {_vec(s['lower_bounds'], 2)} .. {_vec(s['upper_bounds'], 2)}",
        f"t {s['t']:.2f} s, ticks {s['ticks']}, deadline misses {s['deadline_misses']}, "
        f"send errors {s['send_errors']}",
    ])


def run(args) -> int:
    with connect(args, "omr-rt status") as client:
        while True:
            status = client.status()
            if args.json:
                print_json(status)
            else:
                print(format_status(status))
            if not args.watch:
                return 0
            time.sleep(WATCH_PERIOD_S)
            if not args.json:
                print()
