"""Write a synthetic daemon log through the daemon's own logger process: SECONDS at 1 kHz.

    python -m bench.synth_log OUT.mcap SECONDS [cdr|json]

Prints the logger process's CPU seconds, its per-minute CPU fractions' median,
the file's size and the wall time, one line of numbers.

Per tick, as the daemon hands them over: 3 encoder frames received (each with
its own bus time), 3 torque frames sent, a state and a timing record; the
boards' heartbeats at 10 Hz. The values have the statistics of a real run, not
round numbers (a log's size is decided by the noise in its low bits): the daisy
reference of the paper, a tracking error and velocity noise of a few mm and
mm/s, encoder estimates as float32 from the wheel speeds, microseconds of
jitter on the bus times, wake-up and compute times spread as measured. The
records go through :class:`~omr_rt.logs.logger.LogClient` in its blocking
mode, so nothing is dropped and the logger's CPU is its own (this process only
generates).
"""

from __future__ import annotations

import math
import os
import resource
import statistics
import sys
import time

import numpy as np

from omr_rt import config as config_mod
from omr_rt.canbus import cansimple as cs
from omr_rt.control.trajectories import make_trajectory
from omr_rt.logs.layout import frames_received, frames_sent, run_metadata, state_record, timing_record
from omr_rt.logs.logger import LogClient

DT = 0.001
NODES = (0, 1, 2)
WHEEL_ANGLES = (math.radians(30), math.radians(-90), math.radians(150))
WHEEL_RADIUS, WHEEL_DISTANCE = 0.05, 0.2
HEARTBEAT = cs.Heartbeat(0, 8).encode()


def _ar1(noise: np.ndarray, start: np.ndarray, keep: float = 0.995) -> np.ndarray:
    """e[k] = keep e[k-1] + noise[k], row by row (a slowly wandering tracking error)."""
    out = np.empty_like(noise)
    e = start
    for k in range(len(noise)):
        e = keep * e + noise[k]
        out[k] = e
    return out


def ticks(seconds: float, seed: int = 1, block: int = 1000):
    """The record batches of ``seconds`` of 1 kHz ticks, one list per tick (numbers drawn a block
    of ticks at a time: generating must cost less than logging, or it would be the bottleneck)."""
    rng = np.random.default_rng(seed)
    cfg = config_mod.from_dict({})
    reference = make_trajectory(cfg.trajectory, "daisy", cfg.controller)
    wall0 = 1.8e9
    error = np.zeros(3)
    wheel_pos = np.zeros(3)
    angles = np.array(WHEEL_ANGLES)
    enc, torque = cs.ENCODER_LAYOUT.pack, cs.TORQUE_LAYOUT.pack
    total = int(seconds / DT)
    for first in range(0, total, block):
        n = min(block, total - first)
        t = (first + np.arange(n)) * DT
        refs = [reference.sample(x) for x in t.tolist()]  # periodic: an hour goes round it many times
        q_d = np.array([r.q for r in refs])
        qdot_d = np.array([r.qdot for r in refs])
        err = _ar1(rng.normal(0.0, 1e-4, (n, 3)), error)
        error = err[-1]
        q = q_d + err
        qdot = qdot_d + rng.normal(0.0, 3e-3, (n, 3))
        a = angles[None, :] + q[:, 2:3]
        speed = (-np.sin(a) * qdot[:, 0:1] + np.cos(a) * qdot[:, 1:2] + WHEEL_DISTANCE * qdot[:, 2:3]) / WHEEL_RADIUS
        speed_rev = speed / (2 * math.pi) + rng.normal(0.0, 0.01, (n, 3))
        pos = wheel_pos + np.cumsum(speed_rev * DT, axis=0)
        wheel_pos = pos[-1]
        rx_stamps = (wall0 + t + 150e-6)[:, None] + rng.uniform(0.0, 40e-6, (n, 1)) \
            + np.cumsum(rng.uniform(5e-6, 25e-6, (n, 3)), axis=1)
        tau = 0.4 * np.sin(3 * t[:, None] + np.arange(3)[None, :]) + rng.normal(0.0, 0.02, (n, 3))
        sent = wall0 + t + 400e-6 + rng.uniform(0.0, 60e-6, n)
        latency = rng.lognormal(1.6, 0.6, n)
        compute = 35.0 + rng.lognormal(2.0, 0.7, n)
        columns = (t.tolist(), q.tolist(), qdot.tolist(), pos.tolist(), speed_rev.tolist(), rx_stamps.tolist(),
                   tau.tolist(), sent.tolist(), latency.tolist(), compute.tolist())
        for i, (tk, qk, qdk, pk, vk, sk, tauk, sentk, lat, comp) in enumerate(zip(*columns)):
            k = first + i
            rx = [(sk[j], node << 5 | 0x09, 0, 8, enc(pk[j], vk[j])) for j, node in enumerate(NODES)]
            if k % 100 == 0:
                rx += [(sk[2] + 30e-6, node << 5 | 0x01, 0, 8, HEARTBEAT) for node in NODES]
            tx = [(node << 5 | 0x0E, 0, 4, torque(tauk[j])) for j, node in enumerate(NODES)]
            wall_ns = int((wall0 + tk + 450e-6) * 1e9)
            ref = refs[i]
            yield [frames_received(rx), frames_sent(tx, sentk),
                   state_record(wall_ns, tk, tuple(qk), tuple(qdk), ref.q, ref.qdot, ref.qddot, tuple(tauk),
                                tuple(tauk), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0)),
                   timing_record(wall_ns, k, lat, comp, 0, (sentk - sk[0]) * 1e6)]


def _cpu_s(pid: int) -> float:
    """A live process's user + system CPU time [s] (from /proc)."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(path: str, seconds: float, encoding: str = "cdr") -> int:
    start = time.time()
    info = run_metadata("bv", "daisy", DT, (-0.2, -0.2, -0.35), (0.25, 0.25, 0.3), "realtime")
    client = LogClient(os.path.dirname(path) or ".", path, "bench", "", 1.0, 0, 0.0, info, encoding=encoding,
                       blocking=True)
    minutes, last_cpu = [], 0.0
    for k, batch in enumerate(ticks(seconds)):
        for record in batch:
            client.add(record)
        client.flush()
        if k % 60000 == 59999:  # a minute of run: the logger's CPU over it
            client.drain(60.0)
            cpu = _cpu_s(client.pid)
            minutes.append((cpu - last_cpu) / 60.0)
            last_cpu = cpu
    code = client.close(600.0)
    if code != 0:
        print(f"synth_log: the logger exited with {code}", file=sys.stderr)
        return 1
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = usage.ru_utime + usage.ru_stime
    median = statistics.median(minutes) if minutes else cpu / seconds
    print(f"{cpu:.3f} {median:.5f} {os.path.getsize(path)} {time.time() - start:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), *sys.argv[3:4]))
