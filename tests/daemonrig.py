"""Helpers for daemon tests: config files, processes, log inspection."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import tomli_w

from omr_rt.canbus import cansimple as cs
from omr_rt.logs.reader import McapLog

ROOT = Path(__file__).resolve().parent.parent
BASE = (ROOT / "config" / "omr.toml").read_text()


# Limits for tests that are not about them: a loaded 2-core CI machine stalls processes for
# tens of milliseconds, which the defaults would rightly call a fault.
TOLERANT = {"daemon": {"max_encoder_age_s": 0.2, "heartbeat_timeout_s": 1.0},
            "firmware_sim": {"watchdog_timeout_s": 0.5},
            # the daemon's pre-flight measures the encoder period over 50 ms, not the heartbeat's (tests
            # that time a fault from the simulator's start keep their running time before it), and a
            # simulator starved for longer by the machine's load is a warning, not a refusal
            "boards": {"preflight_window_s": 0.05, "preflight": "warn"}}


def _merge(into: dict, table: dict) -> dict:
    for key, value in table.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value
    return into


def write_config(tmp_path, extra: str = "", name="test.toml", base: bool = True, tolerant: bool = True) -> Path:
    """config/omr.toml (or, with base=False, the built-in defaults) with the TOML ``extra``
    merged in key by key; tolerant: TOLERANT's limits under it; the command socket in tmp_path."""
    path = tmp_path / name
    data = tomllib.loads(BASE) if base else {}
    if tolerant:
        _merge(data, copy.deepcopy(TOLERANT))
    # a command socket of the test's own: daemons of tests side by side never meet
    _merge(data, {"commands": {"socket": str(tmp_path / f"{path.stem}.sock")}})
    path.write_text(tomli_w.dumps(_merge(data, tomllib.loads(extra))))
    return path


def start_daemon(channel, config_path, *args, log=None, **popen):
    cmd = [sys.executable, "-m", "omr_rt.cli.main", "run", "--interface", "localcan", "--channel", channel,
           "--config", str(config_path), "--json", *map(str, args)]
    if log:
        cmd += ["--log", str(log)]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def finish(proc, timeout=120):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, (json.loads(out) if out.strip() else None), err


def frames(log_path, topic):
    """[(log_time_ns, node, cmd, data bytes)] of a frame channel."""
    out = []
    for _, t, msg in McapLog(log_path).messages(topics=[topic]):
        node, cmd = cs.split_id(msg["id"])
        out.append((t, node, cmd, bytes(msg["data"])))
    return out


def events(log_path):
    return [(t, m["level"], m["event"], m["detail"]) for _, t, m in McapLog(log_path).messages(topics=["/omr/events"])]
