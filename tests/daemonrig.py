"""Helpers for daemon tests: config files, processes, log inspection."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from omr_rt.canbus import cansimple as cs
from omr_rt.logs.reader import McapLog

ROOT = Path(__file__).resolve().parent.parent
BASE = (ROOT / "config" / "omr.toml").read_text()


# Limits for tests that are not about them: a loaded 2-core CI machine stalls processes for
# tens of milliseconds, which the defaults would rightly call a fault.
TOLERANT = {"daemon": "max_encoder_age_s = 0.2\nheartbeat_timeout_s = 1.0\n",
            "firmware_sim": "watchdog_timeout_s = 0.5\n"}


def write_config(tmp_path, extra: str = "", name="test.toml", base: bool = True, tolerant: bool = True) -> Path:
    """The default config with extra TOML tables appended (a table may appear once);
    base=False: only ``extra`` (built-in defaults for the rest); tolerant: TOLERANT
    for the tables ``extra`` does not give."""
    path = tmp_path / name
    text = (BASE + "\n" if base else "") + extra
    if tolerant:
        for table, keys in TOLERANT.items():
            if f"[{table}]" not in extra:
                text += f"\n[{table}]\n{keys}"
    path.write_text(text)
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
