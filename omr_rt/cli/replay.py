"""``omr-rt replay FILE.mcap``: report, plots, controller re-run, re-injection onto a bus."""

from __future__ import annotations

import sys
from pathlib import Path

from ..analysis.boards_report import format_boards
from ..analysis.replay import report
from ..analysis.rerun import rerun
from ..analysis.tobus import count_frames, to_bus
from ..errors import ConfigError
from .common import load_config, positive_float, print_json
from .run import format_run


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("replay", help="study a run from its MCAP log")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--json", action="store_true", help="print the summary (the keys of run --json, and more)")
    p.add_argument("--plot", metavar="OUT.png", help="the paper's figures 4-7 from the log")
    p.add_argument("--compare", metavar="OTHER.mcap", help="overlay another run on --plot")
    p.add_argument("--rerun", action="store_true", help="re-run estimation and control on the recorded frames")
    p.add_argument("--config", metavar="NEW.toml", help="with --rerun: the config to re-run with")
    p.add_argument("--to-bus", action="store_true", help="send the recorded frames onto a bus")
    p.add_argument("--interface", help="with --to-bus: python-can interface")
    p.add_argument("--channel", help="with --to-bus: python-can channel")
    p.add_argument("--live", nargs="?", const="", metavar="[HOST:]PORT",
                   help="serve the log to Foxglove at its recorded speed (default 127.0.0.1:8765)")
    p.add_argument("--speed", default="1", metavar="X", help="with --to-bus or --live: X times the recorded speed")
    p.add_argument("--direction", choices=("rx", "tx", "both"), default="both", help="with --to-bus")
    p.add_argument("--bitrate", type=int, help="for the bus load (default: the log's config)")
    p.set_defaults(func=run)


def format_report(summary: dict) -> str:
    lines = [f"{summary['log']}: {summary['file_status']}"]
    lines.append(format_run(summary))
    load = summary["bus_load"]
    lines.append(f"bus load {load:.1%} of {summary['bitrate'] / 1e6:g} Mbit/s" if load is not None
                 else "bus load: not measured (no frames, or a lockstep run)")
    for direction in ("rx", "tx"):
        ids = summary["frames_by_id"][direction]
        if ids:
            lines.append(f"frames {direction} by id: " + ", ".join(f"{k} {v}" for k, v in ids.items()))
    lines += format_boards(summary["boards"])
    for e in summary["events"]:
        lines.append(f"  {e['t']:10.3f} s  {e['level']:7}  {e['event']}: {e['detail']}")
    if summary["commands"]:
        lines.append(f"commands: {len(summary['commands'])}")
    for c in summary["commands"]:
        lines.append(f"  {c['t']:10.3f} s  {c['source']}: {c['command']} -> {c['answer']}")
    return "\n".join(lines)


def run(args) -> int:
    if args.config and not args.rerun:
        raise ConfigError("--config goes with --rerun")
    if args.compare and not args.plot:
        raise ConfigError("--compare goes with --plot")
    if args.to_bus and args.live is not None:
        raise ConfigError("--to-bus and --live: give one")
    if args.to_bus:
        return _to_bus(args)
    if args.live is not None:
        return _live(args)
    if args.rerun:
        config = load_config(args, args.config) if args.config else None
        result = rerun(args.file, config)
        if args.json:
            print_json(result)
        else:
            d = result["max_torque_difference_nm"]
            print(f"re-ran {result['steps']} control steps ({result['controller']}, {result['config']}): "
                  f"max |tau_rerun - tau_sent| = [{d[0]:.3g}, {d[1]:.3g}, {d[2]:.3g}] N m; "
                  f"{result['file_status']}")
        return 0
    summary = report(args.file, args.bitrate)
    if args.plot:
        from ..analysis.plotting import plot_runs, plot_timing
        from ..logs.reader import read_record, read_timing

        records = [read_record(args.file)[0]]
        if args.compare:
            records.append(read_record(args.compare)[0])
        for rec, name in zip(records, [args.file, args.compare]):
            rec.label = f"{rec.controller.upper()} ({name})"
        plot_runs(records, args.plot, " vs ".join(r.label for r in records))
        summary["plot"] = args.plot
        timing = read_timing(args.file)
        if timing:
            out = Path(args.plot)
            summary["timing_plot"] = str(plot_timing(timing, out.with_name(out.stem + "-timing.png"),
                                                     f"timing of {args.file}"))
    if args.json:
        print_json(summary)
    else:
        print(format_report(summary))
    return 0


def _to_bus(args) -> int:
    if not (args.interface and args.channel):
        raise ConfigError("--to-bus needs --interface and --channel")
    speed = positive_float(args.speed)
    from tqdm import tqdm

    from ..canbus.bus import open_bus

    total = count_frames(args.file, args.direction)
    bus = open_bus(args.interface, args.channel)
    try:
        with tqdm(total=total, unit="frame", desc="replaying", disable=not sys.stderr.isatty()) as bar:
            result = to_bus(args.file, bus, args.direction, speed, bar.update)
    finally:
        bus.shutdown()
    print(f"sent {result['sent']} frames onto {args.interface}:{args.channel} at {speed:g}x")
    return 0


def _live(args) -> int:
    import dataclasses

    from ..config.schema import LiveConfig
    from ..live.address import parse_address, warning

    speed = positive_float(args.speed)
    host, port = parse_address(args.live)
    # a playback is not live: a deep queue per client, so that a slow reader loses nothing short of
    # 65536 messages behind (a few seconds of a 1 kHz log at --speed 1)
    live = dataclasses.replace(LiveConfig(), enabled=True, host=host, port=port, client_backlog=1 << 16)
    line = warning(host, port, False)
    if line:
        print(f"omr-rt: warning: {line}", file=sys.stderr)
    from ..live.playback import serve_log

    result = serve_log(args.file, live, speed, announce=lambda text: print(f"omr-rt: {text}", file=sys.stderr,
                                                                          flush=True))
    if args.json:
        print_json(result)
    else:
        print(f"played {result['published']} messages of {result['file']} ({result['status']})")
    return 0
