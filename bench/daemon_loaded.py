"""The daemon's timing with two busy processes beside it, beside the same with no load."""

from __future__ import annotations

from .common import Row, private_localcan
from .daemon import daemon_run, miss_percent


def rows() -> list[Row]:
    private_localcan()
    seconds = 20.0
    loaded = daemon_run(seconds, True, "bench-loaded", burners=2)
    quiet = daemon_run(seconds, True, "bench-quiet")
    base = "same, no load"
    return [
        Row(f"daemon 1 kHz {seconds:g} s, 2 busy processes: deadline misses [%]", miss_percent(loaded),
            miss_percent(quiet), base, "<= 0.1"),
        Row("  wake-up lateness p99 [us]", loaded["wake_latency_us"]["p99"], quiet["wake_latency_us"]["p99"], base,
            "<= 100"),
        Row("  compute p99 [us]", loaded["compute_us"]["p99"], quiet["compute_us"]["p99"], base, "<= 100"),
        Row("  frames lost", loaded["frames"]["dropped"], quiet["frames"]["dropped"], base, "0"),
    ]
