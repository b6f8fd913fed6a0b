"""Bench helper processes on localcan.

    python -m bench.can_peer CHANNEL echo [BUSY_US]       send every frame back with id + 1
    python -m bench.can_peer CHANNEL stream RATE SECONDS  send RATE frames/s stamped with
        CLOCK_MONOTONIC, receive everyone else's, print JSON latencies and counts
"""

import json
import struct
import sys
import time

import can

channel, mode = sys.argv[1], sys.argv[2]
busy = float(sys.argv[3]) if mode == "echo" and len(sys.argv) > 3 else 0.0
bus = can.Bus(interface="localcan", channel=channel, busy_poll_us=busy)
print("ready", flush=True)
if mode == "echo":
    while True:
        msg = bus.recv(5.0)
        if msg is None or msg.arbitration_id == 0x7FF:
            break
        bus.send(can.Message(arbitration_id=msg.arbitration_id + 1, data=msg.data, is_extended_id=False))
elif mode == "stream":
    sys.stdin.readline()
    rate, seconds, ident = float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
    period = 1.0 / rate
    start = time.monotonic()
    sent, latencies, received = 0, [], {}
    end = start + seconds
    while True:
        now = time.monotonic()
        if now >= end + 1.0:
            break
        if now < end:
            while sent <= (now - start) / period:
                stamp = time.monotonic_ns()
                bus.send(can.Message(arbitration_id=ident, data=struct.pack("<Q", stamp), is_extended_id=False))
                sent += 1
        deadline = min(start + sent * period, end + 1.0)
        while True:
            msg = bus.recv(max(0.0, deadline - time.monotonic()))
            if msg is None:
                break
            t_rx = time.monotonic_ns()
            latencies.append((t_rx - struct.unpack("<Q", bytes(msg.data))[0]) / 1000.0)
            received[msg.arbitration_id] = received.get(msg.arbitration_id, 0) + 1
            if time.monotonic() >= deadline:
                break
    print(json.dumps({"sent": sent, "received": received, "dropped": bus.frames_dropped,
                      "latencies_us": latencies}), flush=True)
bus.shutdown()
