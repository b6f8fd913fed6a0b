"""Log size per hour and the logger's CPU per second of run: the CDR encoding beside JSON.

One synthetic hour at 1 kHz (:mod:`bench.synth_log`: the daemon's records, with
a real run's statistics) through the daemon's own logger process, once per
encoding, each in a process of its own. The size is the file's; the CPU is the
logger process's, the median of its per-minute figures. The files are kept for
the replay section (keyed by the code that writes them: a change rewrites them).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from .common import ROOT, Row

HOUR_S = 3600.0


def seconds() -> float:
    return float(os.environ.get("OMR_BENCH_LOG_S", "3600"))


def log_file(encoding: str) -> Path:
    """The synthetic log of ``encoding``, written if the code that writes it changed."""
    code = hashlib.sha1()
    for path in sorted((ROOT / "omr_rt" / "logs").glob("*.py")) + [ROOT / "bench" / "synth_log.py"]:
        code.update(path.read_bytes())
    s = seconds()
    path = Path(tempfile.gettempdir()) / f"omr-bench-log-{int(s)}s-{encoding}-{code.hexdigest()[:10]}.mcap"
    stats = path.with_suffix(".txt")
    if not (path.exists() and stats.exists()):
        for old in Path(tempfile.gettempdir()).glob(f"omr-bench-log-{int(s)}s-{encoding}-*"):
            old.unlink()
        out = subprocess.run([sys.executable, "-m", "bench.synth_log", str(path), str(s), encoding], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
        stats.write_text(out)
    return path


def measure(encoding: str) -> tuple[float, float]:
    """(MB per hour, logger CPU per second of run [ms/s])."""
    path = log_file(encoding)
    _, cpu_median, size, _ = path.with_suffix(".txt").read_text().split()
    return int(size) / 1e6 * HOUR_S / seconds(), float(cpu_median) * 1000.0


def rows() -> list[Row]:
    cdr_mb, cdr_cpu = measure("cdr")
    json_mb, json_cpu = measure("json")
    label = f"{seconds() / HOUR_S:g} h" if seconds() >= HOUR_S else f"{seconds():g} s"
    base = '[logging] encoding = "json"'
    return [Row(f"log size, {label} at 1 kHz, every frame and tick [MB/h]", cdr_mb, json_mb, base, "<= 300"),
            Row("  logger CPU per second of run [ms/s]", cdr_cpu, json_cpu, base, "")]
