"""``omr-rt run``: the control daemon (what the systemd unit starts)."""

from __future__ import annotations

import dataclasses
import sys

from ..daemon.service import Daemon, RunOptions
from ..errors import ConfigError
from ..live.address import parse_address, warning
from ..metrics.summary import format_table
from .common import add_run_arguments, load_config, parse_duration, print_json


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("run", help="run the control loop on a CAN bus")
    add_run_arguments(p)
    p.add_argument("--interface", help="python-can interface (default: [can] interface)")
    p.add_argument("--channel", help="python-can channel (default: [can] channel)")
    p.add_argument("--lockstep", action="store_true", help="tick on fresh estimates (firmware-sim --lockstep)")
    p.add_argument("--log", metavar="FILE.mcap", help="log file (default: [logging] folder, by start time)")
    p.add_argument("--hold", action="store_true", help="hold once armed, whatever [daemon] on_start says")
    p.add_argument("--socket", metavar="PATH", help="the command socket (default: [commands] socket)")
    p.add_argument("--live", nargs="?", const="", metavar="[HOST:]PORT",
                   help="serve the run to Foxglove (default: [live] host and port, 127.0.0.1:8765)")
    p.set_defaults(func=run)


def format_run(summary: dict) -> str:
    lines = []
    if "max_abs_velocity" in summary:
        lines.append(format_table([summary]))
    lat, comp, frames = summary["wake_latency_us"], summary["compute_us"], summary["frames"]
    lines += [
        f"ticks {summary['ticks']}, deadline misses {summary['deadline_misses']}, "
        f"skipped {summary['skipped_ticks']} ({summary['mode']})",
        f"wake-up lateness [us] p50 {lat['p50']:.0f}  p99 {lat['p99']:.0f}  max {lat['max']:.0f}",
        f"compute [us]         p50 {comp['p50']:.0f}  p99 {comp['p99']:.0f}  max {comp['max']:.0f}",
        _age_line(summary.get("data_age_us")),
        f"frames rx {frames['rx']}, tx {frames['tx']}, invalid {frames['invalid']}, dropped {frames['dropped']}, "
        f"send errors {frames.get('send_errors', 0)}",
        f"log {summary['log']}",
        f"exit: {summary['exit_reason']}",
    ]
    stop = summary.get("stop")
    if stop:
        lines.append(f"stop: {stop['kind']}" + (f", {stop['duration_s']:.2f} s to rest" if stop["kind"] == "controlled"
                                               else "") + (f"; not confirmed on nodes {stop['unsent']}"
                                                           if stop.get("unsent") else ""))
    lines += [f"warning: {w}" for w in summary["warnings"]]
    return "\n".join(lines)


def _age_line(age) -> str:
    if not age:
        return "data age: not measured"
    return f"data age [us]        p50 {age['p50']:.0f}  p99 {age['p99']:.0f}  max {age['max']:.0f}"


def run(args) -> int:
    if args.hold and args.trajectory:
        raise ConfigError("--hold and --trajectory ask for different things: give one")
    config = load_config(args)
    if args.socket:
        config = config.replace(commands=dataclasses.replace(config.commands, socket=args.socket))
    if args.hold:
        config = config.replace(daemon=dataclasses.replace(config.daemon, on_start="hold"))
    if args.live is not None:
        host, port = parse_address(args.live, config.live.host, config.live.port)
        config = config.replace(live=dataclasses.replace(config.live, enabled=True, host=host, port=port))
        from ..config.checks import check_live

        check_live(config)
    if config.live.enabled:
        line = warning(config.live.host, config.live.port, bool(config.live.tls_cert))
        if line:
            print(f"omr-rt: warning: {line}", file=sys.stderr)
    options = RunOptions(controller=args.controller, trajectory=args.trajectory,
                         duration_s=parse_duration(args), lockstep=args.lockstep,
                         interface=args.interface, channel=args.channel, log=args.log)
    summary = Daemon(config, options).run()
    if args.json:
        print_json(summary)
    else:
        print(format_run(summary))
    if summary["state"] == "REFUSED":  # the pre-flight's failing line, as every refusal: one line on stderr
        print(f"omr-rt: error: {summary['exit_reason']}", file=sys.stderr)
    return summary["exit_code"]
