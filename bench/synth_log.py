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
import random
import resource
import statistics
import sys
import time

from omr_rt import config as config_mod
from omr_rt.canbus import cansimple as cs
from omr_rt.canbus.frames import FLAG_RTR
from omr_rt.control.trajectories import make_trajectory
from omr_rt.logs.layout import frames_received, frames_sent, run_metadata, state_record, timing_record
from omr_rt.logs.logger import LogClient

DT = 0.001
NODES = (0, 1, 2)
WHEEL_ANGLES = (math.radians(30), math.radians(-90), math.radians(150))
WHEEL_RADIUS, WHEEL_DISTANCE = 0.05, 0.2
HEARTBEAT = cs.Heartbeat(0, 8).encode()


def ticks(seconds: float, seed: int = 1):
    """The record batches of ``seconds`` of 1 kHz ticks, one list per tick."""
    rng = random.Random(seed)
    gauss, uniform, lognorm = rng.gauss, rng.uniform, rng.lognormvariate
    cfg = config_mod.from_dict({})
    reference = make_trajectory(cfg.trajectory, "daisy", cfg.controller)
    wall0 = 1.8e9
    error = [0.0, 0.0, 0.0]
    wheel_pos = [0.0, 0.0, 0.0]
    enc, torque = cs.ENCODER_LAYOUT.pack, cs.TORQUE_LAYOUT.pack
    for k in range(int(seconds / DT)):
        t = k * DT
        ref = reference.sample(t)  # periodic: an hour goes round it many times
        error = [0.995 * e + gauss(0.0, 1e-4) for e in error]
        q = tuple(a + e for a, e in zip(ref.q, error))
        qdot = tuple(v + gauss(0.0, 3e-3) for v in ref.qdot)
        phi = q[2]
        stamp = wall0 + t + 150e-6 + uniform(0.0, 40e-6)
        rx = []
        for i, node in enumerate(NODES):
            a = WHEEL_ANGLES[i] + phi
            speed = (-math.sin(a) * qdot[0] + math.cos(a) * qdot[1] + WHEEL_DISTANCE * qdot[2]) / WHEEL_RADIUS
            speed_rev = speed / (2 * math.pi) + gauss(0.0, 0.01)
            wheel_pos[i] += speed_rev * DT
            stamp += uniform(5e-6, 25e-6)
            rx.append((stamp, node << 5 | 0x09, 0, 8, enc(wheel_pos[i], speed_rev)))
        if k % 100 == 0:
            rx += [(stamp + 30e-6, node << 5 | 0x01, 0, 8, HEARTBEAT) for node in NODES]
        tau = tuple(0.4 * math.sin(3 * t + i) + gauss(0.0, 0.02) for i in range(3))
        sent_at = wall0 + t + 400e-6 + uniform(0.0, 60e-6)
        tx = [(node << 5 | 0x0E, 0, 4, torque(tau[i])) for i, node in enumerate(NODES)]
        wall_ns = int((wall0 + t + 450e-6) * 1e9)
        yield [frames_received(rx), frames_sent(tx, sent_at),
               state_record(wall_ns, t, q, qdot, ref.q, ref.qdot, ref.qddot, tau, tau, (0.0, 0.0, 0.0),
                            (1.0, 1.0, 1.0), (1.0, 1.0, 1.0)),
               timing_record(wall_ns, k, lognorm(1.6, 0.6), 35.0 + lognorm(2.0, 0.7), 0)]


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
