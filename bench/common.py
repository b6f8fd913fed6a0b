"""What the sections share: the row they return, medians, private buses, helper processes."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable, NamedTuple

ROOT = Path(__file__).resolve().parent.parent


class Row(NamedTuple):
    figure: str
    value: float | int | None
    baseline: float | int | None
    baseline_name: str
    target: str


def median_of(fn: Callable[[], float], repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def private_localcan() -> None:
    """A localcan folder of this run's own, so that no other bus member meets the bench's."""
    os.environ["OMR_LOCALCAN_DIR"] = tempfile.mkdtemp(prefix="omr-bench-")


def module(name: str, *args, **popen) -> subprocess.Popen:
    """``python -m NAME ARGS`` from the source tree, as a process."""
    return subprocess.Popen([sys.executable, "-m", name, *map(str, args)], cwd=ROOT, **popen)


def peer(*args) -> subprocess.Popen:
    """A :mod:`bench.can_peer` process, once it is on the bus."""
    proc = module("bench.can_peer", *args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc
