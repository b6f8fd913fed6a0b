"""The loop's timing with the live server and a client subscribed to every channel, beside no server.

Pairs of runs of the daemon at the robot's real-time settings (as section daemon), holding, against
firmware-sim: one with ``[live] enabled`` and ``bench.live_client`` reading every channel (CAN frames
included, about 6000 messages a second), one without the server; medians over the pairs.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import tomli_w

from .common import ROOT, Row, module, private_localcan
from .daemon import ROBOT_TIMING, miss_percent

SECONDS, PAIRS = 15.0, 3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _idle() -> None:
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def live_run(channel: str, live: bool) -> tuple[dict, dict]:
    """(the daemon's summary, the client's messages per topic) of one run."""
    folder = tempfile.mkdtemp(prefix="omr-bench-live-")
    cfg = Path(folder) / "bench.toml"
    port = _free_port()
    data = tomllib.loads((ROOT / "config" / "omr.toml").read_text())
    for section, table in tomllib.loads(ROBOT_TIMING).items():  # key by key: omr.toml has a [daemon] too
        data.setdefault(section, {}).update(table)
    # a measurement, not a safety test: other loads on this shared VM starve the simulator now and then
    data["daemon"].update(on_start="hold", max_encoder_loss=1.0)
    data["logging"] = {"folder": folder}
    data["commands"] = {"socket": str(Path(folder) / "cmd.sock")}  # never another daemon's
    if live:
        data["live"] = {"enabled": True, "port": port}
    cfg.write_text(tomli_w.dumps(data))

    pin = (lambda: os.sched_setaffinity(0, {0})) if (os.cpu_count() or 1) > 1 else None
    sim = module("firmware_sim", "--config", cfg, "--interface", "localcan", "--channel", channel, "--json",
                 stdout=subprocess.PIPE, preexec_fn=pin)
    daemon = subprocess.Popen([sys.executable, "-m", "omr_rt.cli.main", "run", "--config", str(cfg), "--interface",
                               "localcan", "--channel", channel, "--duration", str(SECONDS), "--json"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the client stands for Foxglove on a laptop: here it must share the robot's CPUs, so it takes only
    # what they leave (SCHED_IDLE), as a remote machine would take none
    client = module("bench.live_client", port, SECONDS + 5, stdout=subprocess.PIPE, text=True,
                    preexec_fn=_idle) if live else None
    out, err = daemon.communicate()
    received = json.loads(client.communicate()[0] or "{}") if client else {}
    sim.terminate()
    sim.communicate(timeout=30)
    if daemon.returncode != 0:
        try:
            reason = json.loads(out)["exit_reason"]
        except (ValueError, KeyError):
            reason = err.strip() or out[-400:]
        raise SystemExit(f"bench: daemon failed ({'with' if live else 'without'} the live server): {reason}")
    return json.loads(out), received


def rows() -> list[Row]:
    private_localcan()
    on, off, clients = [], [], []
    for k in range(PAIRS):
        off.append(live_run(f"bench-live-off-{k}", False)[0])
        summary, received = live_run(f"bench-live-on-{k}", True)
        on.append(summary)
        clients.append(received)

    def median(runs, figure) -> float:
        return statistics.median(figure(r) for r in runs)

    base = f"same, no live server (median of {PAIRS})"
    p99 = lambda r: r["compute_us"]["p99"]  # noqa: E731
    per_s = lambda topic: statistics.median(c.get(topic, 0) for c in clients) / SECONDS  # noqa: E731
    return [
        Row(f"daemon 1 kHz {SECONDS:g} s, live client on every channel: compute p99 [us]", median(on, p99),
            median(off, p99), base, "on - off <= 10"),
        Row("  compute p50 [us]", median(on, lambda r: r["compute_us"]["p50"]),
            median(off, lambda r: r["compute_us"]["p50"]), base, "-"),
        Row("  deadline misses [%]", median(on, miss_percent), median(off, miss_percent), base, "<= 0.1"),
        Row("  wake-up lateness p99 [us]", median(on, lambda r: r["wake_latency_us"]["p99"]),
            median(off, lambda r: r["wake_latency_us"]["p99"]), base, "<= 100"),
        Row("  log batches dropped", max(r["log_dropped_batches"] for r in on),
            max(r["log_dropped_batches"] for r in off), base, "0"),
        Row("  client got /omr/state, /can/rx [1/s]", round(per_s("/omr/state")), round(per_s("/can/rx")),
            "(/can/rx, the other column)", "50 (rate_hz); all frames"),
    ]
