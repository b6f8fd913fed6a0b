"""``omr-rt setup-boards``: write the settings the config needs to the boards (RxSdo), save, reboot.

Shows every change and asks before writing anything; ``--yes`` answers for a
script. Needs the boards' ``flat_endpoints.json`` ([boards] endpoints_json or
``--endpoints``).
"""

from __future__ import annotations

import sys

from ..boards import setup
from ..boards.judge import Line
from ..boards.preflight import format_table
from ..canbus.bus import open_bus
from ..daemon.hardware import OdriveAxes
from ..errors import ConfigError
from .check_boards import check, endpoints_of
from .common import add_config_argument, load_config


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("setup-boards", help="write the settings omr-rt needs to the boards, save and reboot")
    add_config_argument(p)
    p.add_argument("--interface", help="python-can interface (default: [can] interface)")
    p.add_argument("--channel", help="python-can channel (default: [can] channel)")
    p.add_argument("--endpoints", metavar="FILE", help="flat_endpoints.json (default: [boards] endpoints_json)")
    p.add_argument("--yes", action="store_true", help="write without asking")
    p.set_defaults(func=run)


def _show(value) -> str:
    return "?" if value is None else (f"{value:.4g}" if isinstance(value, float) else str(value))


def run(args) -> int:
    config = load_config(args)
    endpoints = endpoints_of(args, config)
    if endpoints is None:
        raise ConfigError("setup-boards needs the boards' flat_endpoints.json: [boards] endpoints_json or --endpoints")
    bus = open_bus(args.interface or config.can.interface, args.channel or config.can.channel, config.can.bitrate)
    try:
        hw = OdriveAxes.from_config(bus, config)
        seen = check(hw, config, endpoints, window_s=0.3)  # versions, presence, what is set now
        blocking = [line for line in seen.refused if line.check in ("present", "firmware", "protocol")
                    or (line.check == "settings" and "endpoints file" in line.value)]
        if blocking:
            print(format_table(blocking))
            raise ConfigError(blocking[0].text())
        setup.check_idle(hw)
        values = setup.read_values(hw, endpoints, list(setup.wanted_settings(config)))
        changes, absent = setup.plan(values, endpoints, config)
        for path in absent:
            print(f"not in {endpoints.source}: {path} (set it by hand)")
        if not changes:
            print(f"nodes {', '.join(map(str, hw.node_ids))}: every setting is as {config.source} needs")
            return 0
        print(format_table([Line(c.node, c.path, f"{_show(c.now)} -> {_show(c.new)}", "change") for c in changes]))
        nodes = sorted({c.node for c in changes})
        if not args.yes:
            print(f"Write these {len(changes)} settings to node(s) {', '.join(map(str, nodes))}, save them and "
                  "reboot those boards? [y/N] ", end="", flush=True)
            answer = sys.stdin.readline().strip().lower()
            if answer not in ("y", "yes"):
                print("nothing written")
                return 1
        rebooted = setup.apply(hw, endpoints, changes)
        print(f"wrote {len(changes)} settings, saved and rebooted node(s) {', '.join(map(str, rebooted))}; "
              "omr-rt check-boards shows them")
        return 0
    finally:
        bus.shutdown()
