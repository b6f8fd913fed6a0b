"""localcan's blocking round trip between two processes, beside python-can's ``virtual`` bus
(two threads of one process) and a bare Unix datagram echo (the kernel's wake-up floor).

The two processes of each round trip, localcan's and the bare echo's, run pinned to the
same two CPUs: where the scheduler puts them decides the figure (on one CPU a wake-up is a
context switch of a few microseconds, across two an inter-processor interrupt of tens in a
VM), so only pinned they compare. The rounds alternate, localcan then the echo, and the ratio
is the median of each round's own ratio, so that load from outside hits both alike.
"""

from __future__ import annotations

import contextlib
import os
import socket
import statistics
import tempfile
import threading
import time

import can

from .common import Row, median_of, peer, private_localcan

END_ID = 0x7FF
ROUNDS, TRIPS = 7, 1000


def _two_cpus() -> tuple[int, int]:
    """The CPUs for this process and its peer: two of those we may use (one twice if only one)."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[0], cpus[-1]


@contextlib.contextmanager
def _pinned(cpu: int):
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


def _round_trips(bus, count: int) -> float:
    samples = []
    for k in range(count):
        start = time.perf_counter()
        bus.send(can.Message(arbitration_id=0x100, data=k.to_bytes(4, "little"), is_extended_id=False))
        reply = bus.recv(2.0)
        samples.append(time.perf_counter() - start)
        assert reply is not None and reply.arbitration_id == 0x101
    return statistics.median(samples) * 1e6


class LocalcanEcho:
    """A :mod:`bench.can_peer` echo on CPU ``cpu`` and our end of its bus."""

    def __init__(self, cpu: int, busy_us: float = 0.0):
        self.proc = peer("rtt", "echo", busy_us)
        os.sched_setaffinity(self.proc.pid, {cpu})
        self.bus = can.Bus(interface="localcan", channel="rtt", busy_poll_us=busy_us)

    def median_us(self, count: int = TRIPS) -> float:
        return _round_trips(self.bus, count)

    def close(self) -> None:
        self.bus.send(can.Message(arbitration_id=END_ID, data=b"", is_extended_id=False))
        self.bus.shutdown()
        self.proc.wait(10)
        self.proc.stdout.close(), self.proc.stdin.close()


class UnixEcho:
    """A forked child on CPU ``cpu`` that sends every datagram back."""

    def __init__(self, cpu: int):
        self.folder = tempfile.mkdtemp()
        self.ours, theirs = (socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in range(2))
        self.ours.bind(f"{self.folder}/a"), theirs.bind(f"{self.folder}/b")
        self.pid = os.fork()
        if self.pid == 0:
            os.sched_setaffinity(0, {cpu})
            while (data := theirs.recv(64)) != b"q":
                theirs.sendto(data, f"{self.folder}/a")
            os._exit(0)
        theirs.close()

    def median_us(self, count: int = TRIPS) -> float:
        samples, ours, to = [], self.ours, f"{self.folder}/b"
        for _ in range(count):
            start = time.perf_counter()
            ours.sendto(b"x" * 26, to)
            ours.recv(64)
            samples.append(time.perf_counter() - start)
        return statistics.median(samples) * 1e6

    def close(self) -> None:
        self.ours.sendto(b"q", f"{self.folder}/b")
        os.waitpid(self.pid, 0)
        self.ours.close()


def pinned_round_trips() -> tuple[list, list, float]:
    """(localcan medians, echo medians, localcan with busy_poll_us=200) [us], ROUNDS each."""
    here, there = _two_cpus()
    with _pinned(here):
        ours, echo = LocalcanEcho(there), UnixEcho(there)
        try:
            pairs = [(ours.median_us(), echo.median_us()) for _ in range(ROUNDS)]
        finally:
            ours.close(), echo.close()
        busy = LocalcanEcho(there, 200.0)
        try:
            busy_us = statistics.median(busy.median_us() for _ in range(ROUNDS))
        finally:
            busy.close()
    return [p[0] for p in pairs], [p[1] for p in pairs], busy_us


def virtual_rtt() -> float:
    a = can.Bus(interface="virtual", channel="bench-rtt")
    b = can.Bus(interface="virtual", channel="bench-rtt")

    def serve():
        while (msg := b.recv(2.0)) is not None and msg.arbitration_id != END_ID:
            b.send(can.Message(arbitration_id=msg.arbitration_id + 1, data=msg.data, is_extended_id=False))

    thread = threading.Thread(target=serve)
    thread.start()
    value = _round_trips(a, TRIPS)
    a.send(can.Message(arbitration_id=END_ID, data=b"", is_extended_id=False))
    thread.join()
    a.shutdown(), b.shutdown()
    return value


def rows() -> list[Row]:
    private_localcan()
    ours, floor, busy = pinned_round_trips()
    ratio = statistics.median(o / f for o, f in zip(ours, floor))
    baseline = median_of(virtual_rtt, 5)
    virtual = "python-can virtual, 2 threads"
    return [Row("localcan round trip, 2 processes on 2 CPUs [us]", statistics.median(ours), baseline, virtual,
                ">= 5x lower"),
            Row("  same, busy_poll_us=200 [us]", busy, baseline, virtual, ">= 5x lower"),
            Row("  bare Unix datagram echo, the same 2 CPUs [us]", statistics.median(floor), baseline, virtual,
                "(the floor)"),
            Row("  localcan / bare echo, median of rounds", round(ratio, 3), None, "-", "<= 1.5")]
