"""A bus member in its own process, for tests/test_localcan.py.

    python localcan_member.py CHANNEL send N ID     send N frames with id ID, data = counter
    python localcan_member.py CHANNEL record N      print the first N frames seen (own included)
    python localcan_member.py CHANNEL mixed N ID    send N and record 3N frames (own included)
    python localcan_member.py CHANNEL idle          join and wait for SIGKILL
"""

import json
import struct
import sys
import time

import can

channel, mode = sys.argv[1], sys.argv[2]
bus = can.Bus(interface="localcan", channel=channel, receive_own_messages=True)
print("joined", flush=True)
sys.stdin.readline()  # the test says go when everybody has joined
seen = []


def record(limit, timeout=20.0):
    deadline = time.monotonic() + timeout
    while len(seen) < limit and time.monotonic() < deadline:
        msg = bus.recv(0.2)
        if msg is not None:
            seen.append([msg.arbitration_id, msg.data.hex()])


if mode == "send" or mode == "mixed":
    n, ident = int(sys.argv[3]), int(sys.argv[4])
    for k in range(n):
        bus.send(can.Message(arbitration_id=ident, data=struct.pack("<I", k), is_extended_id=False))
        if mode == "mixed" and k % 10 == 0:
            time.sleep(0.002)  # about 5000 frames/s per sender: a busy bus, not a flood
            while True:  # interleave reading so that our buffer never fills
                msg = bus.recv(0)
                if msg is None:
                    break
                seen.append([msg.arbitration_id, msg.data.hex()])
    if mode == "mixed":
        record(3 * n)
elif mode == "record":
    record(int(sys.argv[3]))
elif mode == "idle":
    time.sleep(60)
print(json.dumps({"seen": seen, "dropped": bus.frames_dropped}), flush=True)
bus.shutdown()
