"""``omr-rt check-config FILE``: validate a config without touching the bus."""

from __future__ import annotations

from .. import config as config_mod
from ..canbus.budget import WARN_LOAD
from ..control.trajectories import check_condition_14, make_trajectory
from .common import load_config


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("check-config", help="validate a config file (and the CAN bus budget)")
    p.add_argument("file", metavar="FILE")
    p.set_defaults(func=run)


def check(config) -> list[str]:
    """All checks beyond loading; returns lines to print (warnings and facts)."""
    t = config.trajectory
    if t.name == "path":
        timed, points = config_mod.load_waypoints(config)
        lines = [f"{len(points)} {'timed ' if timed else ''}waypoints in {t.path.file}, shaped within condition (14)"]
    else:
        check_condition_14(make_trajectory(t, controller=config.controller), config.controller, t.duration_s)
        lines = [f"condition (14) holds for {t.name} over {t.duration_s:g} s"]
    budget = config_mod.budget_of(config)
    warn = "warning: " if budget.load > WARN_LOAD else ""
    lines.append(f"{warn}{budget.describe()}" + (f"; above {WARN_LOAD:.0%}" if warn else ""))
    return lines


def run(args) -> int:
    config = load_config(args, args.file)
    for line in check(config):
        print(line)
    print(f"{args.file}: ok")
    return 0
