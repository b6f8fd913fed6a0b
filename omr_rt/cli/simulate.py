"""``omr-rt simulate``: the offline closed loop of section 4.1."""

from __future__ import annotations

from ..analysis.simulator import setup_from, simulate
from ..config.schema import INTEGRATOR_NAMES
from ..logs.layout import RUN_METADATA, run_metadata
from ..logs.writer import LogWriter, write_run_record
from ..metrics.summary import format_table, summarize
from .common import add_run_arguments, load_config, parse_duration, positive_float, print_json


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="offline closed-loop simulation (no CAN)")
    add_run_arguments(p)
    p.add_argument("--dt", metavar="S", help="step [s] (default: [simulation] dt_s)")
    p.add_argument("--integrator", choices=INTEGRATOR_NAMES, help="default: [simulation] integrator")
    p.add_argument("--log", metavar="FILE.mcap", help="write the state channel to an MCAP file")
    p.add_argument("--plot", metavar="FILE.png", help="plot figures 4-7 of the paper")
    p.add_argument("--compare", action="store_true", help="run BV and CT; plot both; --json prints a list")
    p.set_defaults(func=run)


def run(args) -> int:
    config = load_config(args)
    dt = None if args.dt is None else positive_float(args.dt)
    kinds = ["bv", "ct"] if args.compare else [args.controller or config.controller.kind]
    records = []
    for kind in kinds:
        setup = setup_from(config, kind, args.trajectory, parse_duration(args), dt, args.integrator)
        records.append(simulate(config, setup))
    if args.log:
        for rec in records:
            path = args.log if len(records) == 1 else args.log.replace(".mcap", f"-{rec.controller}.mcap")
            writer = LogWriter(path)
            writer.add_config(config.source, config.text)
            writer.add_metadata(RUN_METADATA, run_metadata(rec.controller, rec.trajectory, rec.dt_s,
                                                           rec.lower_bounds, rec.upper_bounds, "offline"))
            write_run_record(writer, rec)
            writer.finish()
    if args.plot:
        from ..analysis.plotting import plot_runs

        plot_runs(records, args.plot, f"{records[0].trajectory}: " + " vs ".join(r.label for r in records))
    summaries = [summarize(r) for r in records]
    if args.json:
        print_json(summaries[0] if len(summaries) == 1 else summaries)
    else:
        print(format_table(summaries))
    return 0

