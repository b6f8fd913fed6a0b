"""Three localcan members streaming 10k frames/s together for 10 s: loss and one-way latency."""

from __future__ import annotations

import json

import numpy as np

from .common import Row, peer, private_localcan


def rows() -> list[Row]:
    private_localcan()
    rate, seconds = 10_000 / 3, 10.0
    peers = [peer("load", "stream", rate, seconds, ident) for ident in (0x10, 0x20, 0x30)]
    for p in peers:
        p.stdin.write("\n")
        p.stdin.flush()
    results = [json.loads(p.communicate(timeout=60)[0].strip().splitlines()[-1]) for p in peers]
    sent = sum(r["sent"] for r in results)
    expected = sum(sent - r["sent"] for r in results)  # everyone receives everyone else's
    received = sum(sum(r["received"].values()) for r in results)
    latencies = np.concatenate([r["latencies_us"] for r in results])
    return [Row("3 processes, 10k frames/s, 10 s: frames lost", expected - received, None, "-", "0"),
            Row("  one-way latency p50 [us]", float(np.percentile(latencies, 50)), None, "-", "-"),
            Row("  one-way latency p99 [us]", float(np.percentile(latencies, 99)), None, "-", "-")]
