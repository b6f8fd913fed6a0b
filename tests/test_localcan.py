"""Contract of the localcan interface: processes share one bus, one order, counted loss."""

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from omr_rt.localcan import bus_directory

MEMBER = str(Path(__file__).with_name("localcan_member.py"))


def spawn(channel, *args):
    proc = subprocess.Popen([sys.executable, MEMBER, channel, *map(str, args)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "joined", proc.stderr.read()
    return proc


def go(*procs):
    for p in procs:
        p.stdin.write("\n")
        p.stdin.flush()


def result(proc):
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_interface_is_registered_with_python_can(channel):
    with can.Bus(interface="localcan", channel=channel) as a, can.Bus(interface="localcan", channel=channel) as b:
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False))
        got = b.recv(2)
        assert (got.arbitration_id, bytes(got.data), got.is_rx) == (0x123, b"\x01\x02\x03", True)
        assert abs(got.timestamp - time.time()) < 1.0
        assert a.recv(0.05) is None  # no echo unless asked


def test_remote_extended_and_filters(channel):
    with can.Bus(interface="localcan", channel=channel,
                 can_filters=[{"can_id": 0x10, "can_mask": 0x7F0}]) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        tx.send(can.Message(arbitration_id=0x200, data=b"x", is_extended_id=False))  # filtered out
        tx.send(can.Message(arbitration_id=0x1ABCDEF, data=b"", is_extended_id=True))  # filtered out
        tx.send(can.Message(arbitration_id=0x013, is_remote_frame=True, dlc=8, is_extended_id=False))
        got = rx.recv(2)
        assert got.arbitration_id == 0x013 and got.is_remote_frame and got.dlc == 8
        assert rx.recv(0.1) is None


def test_three_processes_see_one_order(channel):
    n = 2000
    members = [spawn(channel, "mixed", n, ident) for ident in (0x10, 0x20, 0x30)]
    go(*members)
    results = [result(p) for p in members]
    orders = [r["seen"] for r in results]
    assert all(len(o) == 3 * n for o in orders)
    assert orders[0] == orders[1] == orders[2]
    # each sender's own frames keep their sending order
    for ident in (0x10, 0x20, 0x30):
        counters = [struct.unpack("<I", bytes.fromhex(d))[0] for i, d in orders[0] if i == ident]
        assert counters == list(range(n))
    assert all(r["dropped"] == 0 for r in results)


def test_join_and_leave_do_not_disturb(channel):
    sender = can.Bus(interface="localcan", channel=channel)
    early = can.Bus(interface="localcan", channel=channel)
    sender.send(can.Message(arbitration_id=1, data=b"a", is_extended_id=False))
    late = can.Bus(interface="localcan", channel=channel)
    sender.send(can.Message(arbitration_id=2, data=b"b", is_extended_id=False))
    early.shutdown()  # leaves
    sender.send(can.Message(arbitration_id=3, data=b"c", is_extended_id=False))
    assert [late.recv(1).arbitration_id, late.recv(1).arbitration_id] == [2, 3]
    assert late.recv(0.05) is None
    late.shutdown()
    sender.shutdown()
    assert [p.name for p in bus_directory(channel).iterdir() if p.name.startswith("m-")] == []


def test_crashed_member_leaves_nothing_that_breaks_the_bus(channel):
    victim = spawn(channel, "idle")
    folder = bus_directory(channel)
    assert len([p for p in folder.iterdir() if p.name.startswith("m-")]) == 1
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    with can.Bus(interface="localcan", channel=channel) as a, can.Bus(interface="localcan", channel=channel) as b:
        for k in range(5):
            a.send(can.Message(arbitration_id=k, data=b"", is_extended_id=False))
        assert [b.recv(1).arbitration_id for _ in range(5)] == list(range(5))
        names = [p.name for p in folder.iterdir() if p.name.startswith("m-")]
        assert len(names) == 2  # the dead member's socket file was removed by the sender
    victim.stdout.close(), victim.stdin.close(), victim.stderr.close()


def test_slow_receiver_loses_counted_frames_without_blocking_the_sender(channel):
    slow = can.Bus(interface="localcan", channel=channel)
    sender = can.Bus(interface="localcan", channel=channel)
    n = 20000
    start = time.monotonic()
    for k in range(n):
        sender.send(can.Message(arbitration_id=5, data=struct.pack("<I", k), is_extended_id=False))
    elapsed = time.monotonic() - start
    received = []

    def drain():
        while (msg := slow.recv(0.2)) is not None:
            received.append(msg)

    drain()
    sender.send(can.Message(arbitration_id=6, data=b"", is_extended_id=False))  # carries the loss count
    drain()
    assert received[-1].arbitration_id == 6
    frames = [struct.unpack("<I", bytes(m.data))[0] for m in received[:-1]]
    assert frames == sorted(frames)  # what arrives is in order
    assert slow.frames_dropped > 0
    assert len(frames) + slow.frames_dropped == n
    assert elapsed < 20  # never blocked (it would hang forever)
    slow.shutdown()
    sender.shutdown()


def test_bus_folder_is_private(channel, private_localcan):
    folder = bus_directory(channel)
    assert folder.stat().st_mode & 0o777 == 0o700
    os.chmod(private_localcan, 0o755)
    with pytest.raises(can.CanInitializationError, match="mode 0700"):
        can.Bus(interface="localcan", channel=channel)
    os.chmod(private_localcan, 0o700)
    with pytest.raises(can.CanInitializationError, match="letters, digits"):
        can.Bus(interface="localcan", channel="../escape")


def test_recv_batch_returns_everything_in_order_and_filters(channel):
    with can.Bus(interface="localcan", channel=channel, receive_own_messages=True,
                 can_filters=[{"can_id": 0x100, "can_mask": 0x700}]) as a, \
            can.Bus(interface="localcan", channel=channel) as b:
        b.send_batch([can.Message(arbitration_id=0x100 + k, data=bytes([k]), is_extended_id=False)
                      for k in range(5)])
        a.send(can.Message(arbitration_id=0x105, data=b"", is_extended_id=False))
        b.send(can.Message(arbitration_id=0x200, data=b"", is_extended_id=False))  # filtered out
        time.sleep(0.05)
        got = a.recv_batch()
        assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102, 0x103, 0x104, 0x105]
        assert a.recv_batch() == []
