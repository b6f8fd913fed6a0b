"""The daemon for 60 s at 1 kHz against firmware-sim in real time, logging on, beside logging off."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import tomli_w

from .common import ROOT, Row, module, private_localcan

# SCHED_FIFO 80, the loop pinned to CPU 1, mlockall and sleep-then-spin, as config/robot.toml
ROBOT_TIMING = """
[daemon]
sched_fifo_priority = 80
cpu_affinity = [1]
lock_memory = true
spin_s = 0.0003
# a measurement, not a safety test: this shared VM stalls 50-100 ms now and then, which would
# (rightly) FAULT the run at the default limits; the stalls show as misses and lateness max
max_encoder_age_s = 0.5
heartbeat_timeout_s = 1.0

[firmware_sim]
watchdog_timeout_s = 0.5
"""


def daemon_run(seconds: float, logging: bool, channel: str, burners: int = 0, extra: str = "",
               base: str = "omr.toml", timing: str = ROBOT_TIMING, client=None) -> dict:
    """The daemon's ``run --json`` summary after ``seconds`` against firmware-sim, both as processes,
    with ``timing``'s real-time settings where the system allows them (the summary's "warnings"
    say what it did not) and ``extra`` TOML after them; the simulator on CPU 0, ``burners`` busy
    processes beside them; ``client(socket_path)`` runs while the daemon does, if given."""
    folder = tempfile.mkdtemp(prefix="omr-bench-daemon-")
    cfg = Path(folder) / "bench.toml"
    text = tomllib.loads((ROOT / "config" / base).read_text())
    for table in (tomllib.loads(timing), tomllib.loads(extra),
                  {"logging": {"enabled": logging, "folder": folder},
                   "commands": {"socket": f"{folder}/cmd.sock"}}):
        for section, keys in table.items():
            text.setdefault(section, {}).update(keys)
    cfg.write_text(tomli_w.dumps(text))
    pin = (lambda: os.sched_setaffinity(0, {0})) if (os.cpu_count() or 1) > 1 else None
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(burners)]
    sim = module("firmware_sim", "--config", cfg, "--interface", "localcan", "--channel", channel, "--json",
                 stdout=subprocess.PIPE, preexec_fn=pin)
    daemon = subprocess.Popen([sys.executable, "-m", "omr_rt.cli.main", "run", "--config", str(cfg), "--interface",
                               "localcan", "--channel", channel, "--duration", str(seconds), "--json"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if client is not None:
        client(Path(folder) / "cmd.sock", daemon)
    out, err = daemon.communicate()
    sim.terminate()
    sim.communicate(timeout=30)
    for proc in busy:
        proc.kill()
        proc.wait()
    if daemon.returncode != 0:
        raise SystemExit(f"bench: daemon failed: {err.strip() or out[-400:]}")
    return json.loads(out)


def all_ticks(run: dict) -> int:
    return run["ticks"] + run["skipped_ticks"]


def miss_percent(run: dict) -> float:
    return 100.0 * run["deadline_misses"] / all_ticks(run)


def rows() -> list[Row]:
    private_localcan()
    seconds = 60.0
    on = daemon_run(seconds, True, "bench-on")
    off = daemon_run(seconds, False, "bench-off")
    lost = on["frames"]["dropped"] + on["log_dropped_batches"]
    base = "same, logging off"
    out = [
        Row(f"daemon 1 kHz {seconds:g} s, logging on: deadline misses [%]", miss_percent(on), miss_percent(off),
            base, "<= 0.1"),
        Row("  wake-up lateness p99 [us]", on["wake_latency_us"]["p99"], off["wake_latency_us"]["p99"], base,
            "<= 100; on - off <= 20"),
        Row("  wake-up lateness max [us]", on["wake_latency_us"]["max"], off["wake_latency_us"]["max"], base, "-"),
        Row("  compute p50 [us]", on["compute_us"]["p50"], off["compute_us"]["p50"], base, "-"),
        Row("  compute p99 [us]", on["compute_us"]["p99"], off["compute_us"]["p99"], base, "<= 100"),
        Row("  skipped ticks (overruns)", on["skipped_ticks"], off["skipped_ticks"], base, "-"),
        Row("  frames lost (bus drops + log batches)", lost, off["frames"]["dropped"], base, "0"),
    ]
    if on["warnings"]:
        out.append(Row("  real-time set-up warnings", len(on["warnings"]), None, "; ".join(on["warnings"]), "-"))
    return out
