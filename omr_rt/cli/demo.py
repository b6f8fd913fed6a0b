"""``omr-rt demo``: the simulator and the daemon as two processes on one bus.

socketcan on vcan0 when it is up, else localcan. Runs the configured
reference (the paper's daisy, one turn, BV) in real time at the configured
rate, writes the log and a PNG of the run, prints a summary, stops both.
``--teleop``: the daemon holds instead, and ``omr-rt teleop`` drives it from
this terminal until X; then the same log, plot and summary.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..canbus.bus import default_bus
from ..errors import OmrError
from ..logs.reader import read_record
from .common import add_config_argument, load_config, parse_duration, print_json
from .run import format_run


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="simulated boards + daemon on a local bus, with log and plot")
    add_config_argument(p)
    p.add_argument("--duration", metavar="S", help="seconds (default: [trajectory] duration_s)")
    p.add_argument("--lockstep", action="store_true", help="deterministic, as fast as the host allows")
    p.add_argument("--json", action="store_true", help="print the daemon's JSON summary")
    p.add_argument("--teleop", action="store_true", help="drive the simulated robot from the keyboard")
    p.set_defaults(func=run)


def _python(*args) -> list[str]:
    return [sys.executable, *args]


def run(args) -> int:
    config = load_config(args)
    duration = parse_duration(args) or config.trajectory.duration_s
    interface, channel = default_bus()
    if interface == "localcan":
        channel = f"demo-{os.getpid()}"  # a bus of its own: two demos never meet
    stamp = time.strftime("%Y%m%d-%H%M%S")
    folder = Path(config.logging.folder)
    log_path, plot_path = folder / f"demo-{stamp}.mcap", folder / f"demo-{stamp}.png"
    common = ["--interface", interface, "--channel", channel] + (["--config", args.config] if args.config else [])
    lockstep = ["--lockstep"] if args.lockstep else []
    print(f"demo: simulator and daemon on {interface}:{channel}, {duration:g} s "
          f"{'lockstep' if args.lockstep else 'real time'}", file=sys.stderr)
    sim = subprocess.Popen(_python("-m", "firmware_sim", *common, *lockstep, "--json"),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    daemon = None
    socket = Path(tempfile.mkdtemp(prefix="omr-demo-")) / "cmd.sock"
    until = ["--hold", "--socket", str(socket)] if args.teleop else ["--duration", str(duration)]
    try:
        daemon = subprocess.Popen(_python("-m", "omr_rt.cli.main", "run", *common, *lockstep, "--json", *until,
                                          "--log", str(log_path)), stdout=subprocess.PIPE, text=True)
        if args.teleop:
            _teleop(daemon, socket)
            daemon.send_signal(signal.SIGTERM)
        else:
            _progress(daemon, duration, not args.lockstep)
        out, _ = daemon.communicate()
    except KeyboardInterrupt:
        if daemon is not None:
            daemon.send_signal(signal.SIGTERM)
            out, _ = daemon.communicate()
        else:
            out = ""
    finally:
        if sim.poll() is None:
            sim.send_signal(signal.SIGTERM)
        sim_out, sim_err = sim.communicate(timeout=30)
    try:
        summary = json.loads(out)
    except json.JSONDecodeError:
        raise OmrError(f"the daemon ended without a summary (exit {daemon.returncode if daemon else '?'})") from None
    if sim.returncode != 0:
        raise OmrError(f"the simulator failed: {sim_err.strip().splitlines()[-1] if sim_err.strip() else sim.returncode}")
    simulator = json.loads(sim_out.strip().splitlines()[-1])
    if summary.get("ticks"):
        from ..analysis.plotting import plot_runs, plot_timing
        from ..logs.reader import read_timing

        record, _ = read_record(log_path)
        record.label = f"{record.controller.upper()} over CAN"
        plot_runs([record], plot_path, f"demo: {record.trajectory}, {record.controller.upper()}, "
                                       f"{interface}:{channel}")
        summary["plot"] = str(plot_path)
        timing_path = plot_path.with_name(plot_path.stem + "-timing.png")
        plot_timing(read_timing(log_path), timing_path, f"demo: the loop's timing, {interface}:{channel}")
        summary["timing_plot"] = str(timing_path)
    summary["simulator"] = simulator
    if args.json:
        print_json(summary)
    else:
        print(format_run(summary))
        if "plot" in summary:
            print(f"plot {summary['plot']}, timing {summary['timing_plot']}")
        print(f"simulator: frames in {simulator['frames_in']}, out {simulator['frames_out']}, "
              f"invalid {simulator['invalid']}, watchdog trips {simulator['watchdog_trips']}")
    return summary["exit_code"]


def _teleop(daemon, socket: Path) -> None:
    """``omr-rt teleop`` in this terminal, once the daemon listens."""
    from argparse import Namespace

    from . import teleop

    deadline = time.monotonic() + 30.0
    while not socket.exists():
        if daemon.poll() is not None or time.monotonic() > deadline:
            return  # its summary says why
        time.sleep(0.1)
    teleop.run(Namespace(socket=str(socket), config=None, speed=0.1, joystick=None))


def _progress(proc, duration: float, realtime: bool) -> None:
    """A progress bar while the daemon runs (by wall time in real time)."""
    if not realtime or not sys.stderr.isatty():
        proc.wait()
        return
    from tqdm import tqdm

    with tqdm(total=round(duration), unit="s", desc="running", leave=False) as bar:
        start = time.monotonic()
        while proc.poll() is None:
            bar.n = min(round(duration), int(time.monotonic() - start))
            bar.refresh()
            time.sleep(0.2)
