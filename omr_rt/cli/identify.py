"""``omr-rt identify LOG.mcap...``: fit the robot's parameters to logged runs (eqs. (1)-(2) with friction)."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from .common import positive_float, print_json


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("identify", help="fit mass, inertias and wheel friction to logged runs")
    p.add_argument("logs", nargs="+", metavar="LOG.mcap", help="logs of omr-rt run (one fit for all)")
    p.add_argument("--json", action="store_true", help="print one JSON object, keyed as the config")
    p.add_argument("--plot", metavar="F.png", help="draw the torques sent against the identified model's")
    p.add_argument("--write-config", metavar="F.toml", help="write the identified [robot] section")
    p.add_argument("--window", metavar="S", help="filter window [s] (default 0.2); longer for noisy speeds")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..identification.identify import WINDOW_S, identify
    from ..identification.logdata import read_run
    from ..identification.output import format_table, robot_toml, summary

    window = WINDOW_S if args.window is None else positive_float(args.window)
    if args.write_config and Path(args.write_config).suffix != ".toml":
        raise ConfigError(f"--write-config {args.write_config}: give a .toml file")
    result = identify([read_run(path) for path in args.logs], window)
    report = summary(result)
    if args.write_config:
        try:
            Path(args.write_config).write_text(robot_toml(result))
        except OSError as exc:
            raise ConfigError(f"cannot write {args.write_config}: {exc.strerror}") from exc
        report["config"] = args.write_config
    if args.plot:
        from ..identification.plot import plot_fit

        plot_fit(result, args.plot)
        report["plot"] = args.plot
    if args.json:
        print_json(report)
    else:
        print(format_table(result))
        for key in ("config", "plot"):
            if key in report:
                print(f"wrote {report[key]}")
    return 0
