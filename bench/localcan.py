"""localcan's blocking round trip between two processes, beside python-can's ``virtual`` bus
(two threads of one process) and a bare Unix datagram echo (the kernel's wake-up floor)."""

from __future__ import annotations

import os
import socket
import statistics
import tempfile
import threading
import time

import can

from .common import Row, median_of, peer, private_localcan

END_ID = 0x7FF


def _round_trips(bus, count: int) -> float:
    samples = []
    for k in range(count):
        start = time.perf_counter()
        bus.send(can.Message(arbitration_id=0x100, data=k.to_bytes(4, "little"), is_extended_id=False))
        reply = bus.recv(2.0)
        samples.append(time.perf_counter() - start)
        assert reply is not None and reply.arbitration_id == 0x101
    return statistics.median(samples) * 1e6


def localcan_rtt(busy_us: float) -> float:
    echo = peer("rtt", "echo", busy_us)
    with can.Bus(interface="localcan", channel="rtt", busy_poll_us=busy_us) as bus:
        value = median_of(lambda: _round_trips(bus, 1000), 5)
        bus.send(can.Message(arbitration_id=END_ID, data=b"", is_extended_id=False))
    echo.wait(10)
    return value


def unix_echo_rtt() -> float:
    """Bare Unix datagram echo between two processes."""
    folder = tempfile.mkdtemp()
    a, b = (socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in range(2))
    a.bind(f"{folder}/a"), b.bind(f"{folder}/b")
    pid = os.fork()
    if pid == 0:
        while (data := b.recv(64)) != b"q":
            b.sendto(data, f"{folder}/a")
        os._exit(0)
    samples = []
    for _ in range(3000):
        start = time.perf_counter()
        a.sendto(b"x" * 26, f"{folder}/b")
        a.recv(64)
        samples.append(time.perf_counter() - start)
    a.sendto(b"q", f"{folder}/b")
    os.waitpid(pid, 0)
    a.close(), b.close()
    return statistics.median(samples) * 1e6


def virtual_rtt() -> float:
    a = can.Bus(interface="virtual", channel="bench-rtt")
    b = can.Bus(interface="virtual", channel="bench-rtt")

    def serve():
        while (msg := b.recv(2.0)) is not None and msg.arbitration_id != END_ID:
            b.send(can.Message(arbitration_id=msg.arbitration_id + 1, data=msg.data, is_extended_id=False))

    thread = threading.Thread(target=serve)
    thread.start()
    value = _round_trips(a, 1000)
    a.send(can.Message(arbitration_id=END_ID, data=b"", is_extended_id=False))
    thread.join()
    a.shutdown(), b.shutdown()
    return value


def rows() -> list[Row]:
    private_localcan()
    ours, busy = localcan_rtt(0.0), localcan_rtt(200.0)
    baseline = median_of(virtual_rtt, 5)
    floor = median_of(unix_echo_rtt, 3)
    return [Row("localcan round trip, 2 processes [us]", ours, baseline, "python-can virtual, 2 threads",
                ">= 5x lower"),
            Row("  same, busy_poll_us=200 [us]", busy, baseline, "python-can virtual, 2 threads", ">= 5x lower"),
            Row("  bare Unix datagram echo, 2 processes [us]", floor, baseline, "python-can virtual, 2 threads",
                "(the floor)")]
