"""Entry point of ``omr-rt``. Errors print one line ``omr-rt: error: ...``."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import OmrError

SUBCOMMANDS = ("simulate", "run", "demo", "replay", "check_config", "send", "status", "teleop", "identify",
               "check_boards", "setup_boards", "check_wheels")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as argparse does, but our prefix
        self.print_usage(sys.stderr)
        print(f"omr-rt: error: {message}", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="omr-rt", description="Bounded-velocity control of an omnidirectional robot over CAN.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__package__}.{name}").add_subparser(subparsers)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except OmrError as exc:
        if args.debug:
            raise
        print(f"omr-rt: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (| head): stop writing, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
