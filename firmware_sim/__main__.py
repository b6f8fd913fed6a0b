"""``firmware-sim``: run the simulated boards until SIGTERM or SIGINT."""

from __future__ import annotations

import argparse
import json
import signal
import sys

from omr_rt import config as config_mod
from omr_rt.canbus.bus import open_bus
from omr_rt.errors import ConfigError, OmrError

from .faults import parse_fault
from .process import Simulator


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="firmware-sim", description="Simulated ODrive boards for omr-rt.")
    p.add_argument("--config", metavar="FILE", help="TOML config (default: config/omr.toml)")
    p.add_argument("--interface", help="python-can interface (default: [can] interface)")
    p.add_argument("--channel", help="python-can channel (default: [can] channel)")
    p.add_argument("--lockstep", action="store_true", help="advance one step per full set of torques")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S s of simulated time")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault, e.g. stall:node=1,at=2.0 (repeatable; see the README)")
    p.add_argument("--json", action="store_true", help="print the exit summary as JSON")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = config_mod.load(args.config)
        for warning in config.warnings:
            print(f"firmware-sim: warning: {warning}", file=sys.stderr)
        interface = args.interface or config.can.interface
        channel = args.channel or config.can.channel
        faults = [parse_fault(spec) for spec in [*config.firmware_sim.faults, *args.fault]]
        for kind in {f.kind for f in faults} & {"delay", "send-error"}:
            if args.lockstep:
                raise ConfigError(f"fault {kind} needs real time (lockstep has no clock to time it by)")
        if any(f.kind == "send-error" for f in faults) and interface != "localcan":
            raise ConfigError("fault send-error needs localcan (on socketcan, wrap the bus in the test)")
        bus = open_bus(interface, channel, config.can.bitrate)
    except OmrError as exc:
        if args.debug:
            raise
        print(f"firmware-sim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    sim = Simulator(config, bus, faults)

    def stop(signum, frame):
        sim.stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        sim.run(lockstep=args.lockstep, duration_s=args.duration)
    finally:
        bus.shutdown()
    summary = {"mode": "lockstep" if args.lockstep else "realtime", "bus": f"{interface}:{channel}",
               **sim.summary()}
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print("firmware-sim: " + ", ".join(f"{k}={v}" for k, v in summary.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
