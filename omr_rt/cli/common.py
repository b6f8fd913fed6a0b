"""Arguments and helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys

from .. import config as config_mod
from ..config.schema import CONTROLLER_KINDS, TRAJECTORY_NAMES
from ..errors import ConfigError


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"must be a positive number: {text!r}")
    return value


def finite_float(text: str) -> float:
    """An argparse type: a finite number, else one line and exit 2."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number: {text!r}")
    return value


def add_config_argument(parser) -> None:
    parser.add_argument("--config", metavar="FILE", help="TOML config (default: config/omr.toml)")


def add_run_arguments(parser) -> None:
    """Options common to simulate and run."""
    add_config_argument(parser)
    parser.add_argument("--controller", choices=CONTROLLER_KINDS, help="default: [controller] kind")
    parser.add_argument("--trajectory", choices=TRAJECTORY_NAMES, help="default: [trajectory] name")
    parser.add_argument("--duration", metavar="S", help="seconds (default: [trajectory] duration_s)")
    parser.add_argument("--json", action="store_true", help="print one JSON summary object")


def parse_duration(args):
    return None if args.duration is None else positive_float(args.duration)


def load_config(args, path=None):
    """The config of ``--config`` (or ``path``), its moved-key warnings on stderr."""
    config = config_mod.load(path or getattr(args, "config", None))
    for warning in config.warnings:
        print(f"omr-rt: warning: {warning}", file=sys.stderr)
    return config


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False, default=float))
