"""Commands at 100 Hz: the shaper's own update per tick, and the loop's compute with a client sending.

The Motion (ruckig's online shaping) sampled once per 1 ms tick for 60 s of simulated time, a new
velocity or goal every 10th tick, beside the same with no commands (one target, then cruising).
Then the daemon for 20 s in real time against firmware-sim, holding, with a client sending a
velocity command every 10 ms (renewed, reversing every second), beside the same run with no client.
"""

from __future__ import annotations

import math
import time

import numpy as np

from omr_rt import config as config_mod
from omr_rt.client import Client, ClientError
from omr_rt.commands.references import References

from .common import Row, private_localcan
from .daemon import daemon_run

TICK = 1e-3


def shaper_p99(commands: bool, ticks: int = 60_000) -> tuple[float, float]:
    motion = References(config_mod.from_dict({})).motion(TICK, (0.0, 0.0, 0.0))
    rng = np.random.default_rng(3)
    motion.velocity((0.2, 0.0, 0.1), 1e9)
    samples = np.empty(ticks)
    clock = time.perf_counter
    for k in range(ticks):
        if commands and k % 10 == 0:
            if k % 20 == 0:
                motion.velocity(tuple(rng.uniform(-1, 1, 3)), 0.5)
            else:
                motion.goal(tuple(rng.uniform(-2, 2, 3)))
        start = clock()
        motion.sample((k + 1) * TICK)
        samples[k] = clock() - start
    return float(np.percentile(samples, 99) * 1e6), float(np.percentile(samples, 50) * 1e6)


def _sender(stop_after: float):
    def client(path, daemon) -> None:
        deadline = time.monotonic() + 30.0
        while True:  # the daemon starts its command server first thing
            try:
                robot = Client(path, source="bench")
                break
            except ClientError:
                if time.monotonic() > deadline or daemon.poll() is not None:
                    return
                time.sleep(0.05)
        with robot:
            while robot.status()["state"] != "HOLD":
                time.sleep(0.05)
            start = time.monotonic()
            while (now := time.monotonic()) - start < stop_after and daemon.poll() is None:
                sign = 1.0 if int(now - start) % 2 == 0 else -1.0
                robot.velocity(0.1 * sign, 0.05 * math.sin(now), 0.1 * sign)
                time.sleep(0.01)
    return client


def rows() -> list[Row]:
    with_p99, with_p50 = shaper_p99(True)
    without_p99, _ = shaper_p99(False)
    out = [Row("shaper update per tick, commands at 100 Hz, p99 [us]", with_p99, without_p99, "no commands",
               "<= 20"),
           Row("  p50 [us]", with_p50, None, "-", "-")]
    private_localcan()
    hold = "[daemon]\non_start = \"hold\"\n"
    seconds = 20.0
    sending = daemon_run(seconds, True, "bench-commands", extra=hold, client=_sender(seconds - 4.0))
    quiet = daemon_run(seconds, True, "bench-no-commands", extra=hold)
    out.append(Row(f"daemon {seconds:g} s, velocity commands at 100 Hz: compute p99 [us]",
                   sending["compute_us"]["p99"], quiet["compute_us"]["p99"], "no client", "<= 100"))
    return out
