"""firmware-sim's CPU at 1 kHz with a host sending torques, beside the same with no host traffic."""

from __future__ import annotations

import resource
import subprocess
import time

import can

from omr_rt.canbus import cansimple as cs

from .common import Row, module, private_localcan

SECONDS = 5.0


def cpu_percent(with_host: bool) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = module("firmware_sim", "--interface", "localcan", "--channel", "cpu", stdout=subprocess.DEVNULL)
    with can.Bus(interface="localcan", channel="cpu") as host:
        time.sleep(1.0)  # start-up (counted: the figure is an upper bound)
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < SECONDS:
            if with_host:
                for node in (0, 1, 2):
                    frame_id, data = cs.encode(node, cs.SetInputTorque(0.0))
                    host.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            k += 1
            while host.recv(0) is not None:
                pass
            time.sleep(max(0.0, start + k * 0.001 - time.monotonic()))
        proc.terminate()
        proc.wait(10)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return 100.0 * cpu / (SECONDS + 1.0)  # includes start-up: an upper bound


def rows() -> list[Row]:
    private_localcan()
    return [Row("firmware-sim CPU at 1 kHz, host sending torques [% of a core]", cpu_percent(True),
                cpu_percent(False), "same, no host traffic", "-")]
