"""``omr-rt replay``'s report over a synthetic one-hour 1 kHz log, beside the mcap library's reader
with json.loads. Each reader runs in a process of its own (:mod:`bench.replay_read`), so that peak
memory is its own."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from .common import ROOT, Row


def _measure(reader: str, path: Path) -> tuple[float, float]:
    out = subprocess.run([sys.executable, "-m", "bench.replay_read", reader, str(path)], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.split()
    count, elapsed, peak_kib = int(out[0]), float(out[1]), int(out[2])
    return count / elapsed, peak_kib / 1024.0


def rows() -> list[Row]:
    seconds = float(os.environ.get("OMR_BENCH_REPLAY_S", "3600"))
    path = Path(tempfile.gettempdir()) / f"omr-bench-replay-{int(seconds)}s.mcap"
    if not path.exists():  # kept between runs: writing an hour takes minutes
        subprocess.run([sys.executable, "-m", "bench.synth_log", str(path) + ".tmp", str(seconds)], cwd=ROOT,
                       check=True)
        os.replace(str(path) + ".tmp", path)
    ours_rate, ours_mem = _measure("ours", path)
    base_rate, base_mem = _measure("mcap", path)
    label = f"{seconds / 3600:g} h" if seconds >= 3600 else f"{seconds:g} s"
    base = "mcap make_reader loop + json.loads"
    return [Row(f"replay report, {label} at 1 kHz: messages/s", ours_rate, base_rate, base, ">= 200000"),
            Row("  peak memory [MB]", ours_mem, base_mem, base, "<= 300")]
