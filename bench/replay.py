"""``omr-rt replay``'s report over the synthetic one-hour 1 kHz logs of :mod:`bench.log_size`, CDR and
JSON, beside the mcap library's reader with json.loads on the JSON one. Each reader runs in a process of
its own (:mod:`bench.replay_read`), so that peak memory is its own. Messages are counted as the report
sees them: a CDR message holding a tick's frames counts as its frames."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .common import ROOT, Row
from .log_size import HOUR_S, log_file, seconds


def _measure(reader: str, path: Path) -> tuple[float, float]:
    out = subprocess.run([sys.executable, "-m", "bench.replay_read", reader, str(path)], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.split()
    count, elapsed, peak_kib = int(out[0]), float(out[1]), int(out[2])
    return count / elapsed, peak_kib / 1024.0


def rows() -> list[Row]:
    cdr, json_log = log_file("cdr"), log_file("json")
    cdr_rate, cdr_mem = _measure("ours", cdr)
    json_rate, json_mem = _measure("ours", json_log)
    base_rate, base_mem = _measure("mcap", json_log)
    label = f"{seconds() / HOUR_S:g} h" if seconds() >= HOUR_S else f"{seconds():g} s"
    base = "mcap make_reader loop + json.loads (JSON log)"
    return [Row(f"replay report, {label} at 1 kHz, CDR log: messages/s", cdr_rate, base_rate, base, ">= 200000"),
            Row("  peak memory [MB]", cdr_mem, base_mem, base, "<= 300"),
            Row(f"replay report, {label} at 1 kHz, JSON log: messages/s", json_rate, base_rate, base, ">= 200000"),
            Row("  peak memory [MB]", json_mem, base_mem, base, "<= 300")]
