"""``omr-rt check-boards``: the pre-flight check of the boards on the bus, as the daemon runs it before arming."""

from __future__ import annotations

from ..boards.endpoints import load_endpoints
from ..boards.preflight import Preflight, PreflightError, format_table
from ..canbus.bus import open_bus
from ..daemon.hardware import OdriveAxes
from ..daemon.loop import Loop
from ..realtime.clocks import RealtimeClock
from .common import add_config_argument, load_config, positive_float, print_json

PERIOD_S = 0.005  # the loop's period, as the daemon's pre-run phases


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("check-boards", help="check the motor boards: firmware, rates, errors, watchdog, limits")
    add_config_argument(p)
    p.add_argument("--interface", help="python-can interface (default: [can] interface)")
    p.add_argument("--channel", help="python-can channel (default: [can] channel)")
    p.add_argument("--window", default="1.0", metavar="S", help="measure periods and bus load this long (default 1 s)")
    p.add_argument("--endpoints", metavar="FILE", help="flat_endpoints.json (default: [boards] endpoints_json)")
    p.add_argument("--json", action="store_true", help="print the lines as JSON")
    p.set_defaults(func=run)


def endpoints_of(args, config):
    path = args.endpoints or config.boards.endpoints_json
    if not path:
        return None
    return load_endpoints(path, None if args.endpoints else config.source)


def check(hw, config, endpoints, window_s: float) -> Preflight:
    """Run the pre-flight on ``hw`` on a loop of its own; the phase with its lines."""
    phase = Preflight(hw, config, endpoints, window_s=window_s)
    Loop(hw.read, lambda now: None).run(phase, RealtimeClock(PERIOD_S), lambda: False)
    return phase


def run(args) -> int:
    config = load_config(args)
    window = positive_float(args.window)
    endpoints = endpoints_of(args, config)
    bus = open_bus(args.interface or config.can.interface, args.channel or config.can.channel, config.can.bitrate)
    try:
        phase = check(OdriveAxes.from_config(bus, config), config, endpoints, window)
    finally:
        bus.shutdown()
    if args.json:
        print_json([line.as_dict() for line in phase.lines])
    else:
        print(format_table(phase.lines))
    refused = phase.refused
    if refused:
        raise PreflightError(f"{refused[0].text()}" + (f" (and {len(refused) - 1} more refused)" if len(refused) > 1
                                                       else ""))
    return 0
