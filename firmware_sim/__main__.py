"""``firmware-sim``: run the simulated boards until SIGTERM or SIGINT.

``--hand``: a person's hand, from standard input: a line ``turn WHEEL TURNS``
turns wheel 1, 2 or 3 by TURNS wheel turns (positive: the way it pushes)
over half a second, as ``omr-rt check-wheels`` asks a person to.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import threading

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
    p.add_argument("--wheel-nodes", metavar="A,B,C", help="the boards on wheels 1, 2, 3 (a miswired robot; default: "
                                                          "[firmware_sim] wheel_nodes)")
    p.add_argument("--motor-directions", metavar="A,B,C", help="per wheel 1 or -1, -1 a motor mounted the other way "
                                                               "round (default: [firmware_sim] motor_directions)")
    p.add_argument("--in-air", action="store_true", help="the robot is lifted: each wheel turns alone")
    p.add_argument("--hand", action="store_true", help="read 'turn WHEEL TURNS' lines from standard input")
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
        config = _with_wiring(config, args)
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
    if args.hand:
        threading.Thread(target=_hand, args=(sim,), daemon=True).start()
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


def _numbers(text: str, what: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"{what}: expected numbers separated by commas, got {text!r}") from None


def _with_wiring(config, args):
    """The config with the command line's wiring options, checked as the config's own."""
    changes = {}
    if args.wheel_nodes:
        changes["wheel_nodes"] = _numbers(args.wheel_nodes, "--wheel-nodes")
    if args.motor_directions:
        directions = _numbers(args.motor_directions, "--motor-directions")
        if len(directions) != 3:
            raise ConfigError("--motor-directions: three values, one per wheel")
        changes["motor_directions"] = tuple(directions)
    if args.in_air:
        changes["wheels_in_air"] = True
    if not changes:
        return config
    updated = config.replace(firmware_sim=dataclasses.replace(config.firmware_sim, **changes))
    config_mod.validate(updated)
    return updated


def _hand(sim) -> None:
    """Standard input's 'turn WHEEL TURNS' lines, to the plant; a bad line is said on stderr and skipped."""
    for line in sys.stdin:
        words = line.split()
        try:
            if len(words) != 3 or words[0] != "turn" or words[1] not in ("1", "2", "3"):
                raise ValueError
            sim.plant.turn_by_hand(int(words[1]) - 1, float(words[2]))
        except ValueError:
            print(f"firmware-sim: hand: expected 'turn WHEEL TURNS' (wheel 1-3), got {line.strip()!r}",
                  file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
