"""Contract of the localcan interface: processes share one bus, one order, counted loss."""

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import uuid
import zlib
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omr_rt.canbus.frames import FLAG_BRS, FLAG_ESI, FLAG_EXTENDED, FLAG_FD, FLAG_RTR, accepts
from omr_rt.canbus.localcan import bus as localcan
from omr_rt.canbus.localcan.bus import bus_directory
from omr_rt.canbus.localcan.ring import CRC_RESIDUE, MAX_BATCH, SLOTS, Reader, Ring, encode_slot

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
    sender.send(can.Message(arbitration_id=6, data=b"", is_extended_id=False))  # the end marker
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


def test_a_lapped_receiver_counts_exactly_what_the_ring_overwrote(channel):
    with can.Bus(interface="localcan", channel=channel) as slow, \
            can.Bus(interface="localcan", channel=channel) as sender:
        extra = 100
        sender.send_records([(5, 0, 4, struct.pack("<I", k)) for k in range(SLOTS + extra)])
        got = slow.recv_records()
        assert slow.frames_dropped == extra
        assert [struct.unpack("<I", r[4])[0] for r in got] == list(range(extra, SLOTS + extra))
        assert slow.recv_records() == []


def test_a_bad_record_sends_nothing_of_its_batch(channel):
    with can.Bus(interface="localcan", channel=channel) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        with pytest.raises(can.CanOperationError, match="at most 8 data bytes"):
            tx.send_records([(1, 0, 1, b"a"), (2, 0, 9, b"123456789"), (3, 0, 1, b"c")])
        with pytest.raises(can.CanOperationError, match="at most 8 data bytes"):
            tx.send(can.Message(arbitration_id=4, data=b"x" * 12, is_fd=False))
        tx.send_records([(7, 0, 1, b"z")])
        assert [(r[1], r[4]) for r in rx.recv_records()] == [(7, b"z")]


@pytest.mark.parametrize("record, error", [
    ((1, FLAG_FD, 65, b"x" * 65), "at most 64 data bytes"),
    ((1, FLAG_FD | FLAG_RTR, 8, b""), "CAN FD has no remote frames"),
    ((1, FLAG_BRS, 1, b"x"), "are CAN FD flags"),
    ((1, FLAG_ESI, 1, b"x"), "are CAN FD flags"),
    ((1, FLAG_RTR, 9, b""), "at most 8 data bytes"),
])
def test_a_frame_no_wire_carries_gets_one_clear_error(channel, record, error):
    with can.Bus(interface="localcan", channel=channel) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        with pytest.raises(can.CanOperationError, match=f"^localcan: .*{error}"):
            tx.send_records([(7, 0, 1, b"z"), record])
        assert rx.recv_records() == []


def test_fd_records_carry_64_bytes_and_are_padded_to_a_length_a_dlc_can_say(channel):
    with can.Bus(interface="localcan", channel=channel) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        payload = bytes(range(64))
        tx.send_records([(0x10, FLAG_FD, 64, payload), (0x11, FLAG_FD | FLAG_BRS | FLAG_ESI, 10, payload[:10]),
                         (0x12, FLAG_FD | FLAG_EXTENDED, 0, b""), (0x13, 0, 8, payload[:8])])
        got = [r[1:] for r in rx.recv_records()]
        assert got == [(0x10, FLAG_FD, 64, payload),
                       (0x11, FLAG_FD | FLAG_BRS | FLAG_ESI, 12, payload[:10] + b"\0\0"),
                       (0x12, FLAG_FD | FLAG_EXTENDED, 0, b""), (0x13, 0, 8, payload[:8])]


# -- the ring alone -------------------------------------------------------------------


def test_a_slot_is_laid_out_byte_for_byte():
    slot = encode_slot(0x0102030405060708, 0.5, 0xAABBCCDD, 0x1ABCDEF, FLAG_FD | FLAG_EXTENDED, 12, b"\x11\x22")
    assert slot[:28] == bytes.fromhex("0807060504030201" "000000000000e03f" "efcdab01" "ddccbbaa" "09" "0c" "02" "00")
    assert slot[28:92] == b"\x11\x22" + bytes(62)
    assert len(slot) == 96 and int.from_bytes(slot[92:], "little") == zlib.crc32(slot[:92])
    assert zlib.crc32(slot) == CRC_RESIDUE


def test_the_ring_hands_every_reader_one_order_and_skips_its_own_unless_asked(tmp_path):
    ring = Ring(tmp_path)
    me, other = Reader(ring, me=1), Reader(ring, me=2)
    assert ring.publish([(0x10, 0, 1, b"a"), (0x11, FLAG_RTR, 4, b"")], sender=1) > 0
    stamp = ring.publish([(0x12, FLAG_FD, 12, bytes(12))], sender=2)
    mine, theirs, with_own = [], [], []
    assert other.collect(theirs, own_too=False) and me.collect(mine, own_too=False)
    assert [r[1:] for r in theirs] == [(0x10, 0, 1, b"a"), (0x11, FLAG_RTR, 4, b"")]  # sender 1's
    assert [r[1:] for r in mine] == [(0x12, FLAG_FD, 12, bytes(12))] and mine[0][0] == stamp  # sender 2's
    late = Reader(ring, me=1)  # sees what is published after it was made, its own too if asked
    ring.publish([(0x13, 0, 0, b"")], sender=1)
    ring.publish([(0x14, 0, 0, b"")], sender=2)
    assert late.collect(with_own, own_too=True, with_origin=True)
    assert [(r[1], own) for r, own in with_own] == [(0x13, True), (0x14, False)]
    assert ring.head == 5 and me.dropped == other.dropped == late.dropped == 0
    ring.close()


def test_a_batch_is_at_most_max_batch_frames_and_a_slot_at_most_64_bytes(tmp_path):
    ring = Ring(tmp_path)
    with pytest.raises(ValueError, match=f"at most {MAX_BATCH}"):
        ring.publish([(1, 0, 0, b"")] * (MAX_BATCH + 1), sender=1)
    with pytest.raises(ValueError, match="a slot holds 64"):
        ring.publish([(1, 0, 0, b""), (2, FLAG_FD, 65, bytes(65))], sender=1)
    assert ring.head == 0  # nothing of either batch was published
    ring.close()


def test_a_slot_overwritten_mid_read_by_a_lapping_writer_is_counted_exactly(tmp_path):
    """The reader is exactly one ring behind: its next slot is not lapped by the head yet, but a
    writer in the middle of a batch has already written the frame one lap on into it."""
    ring = Ring(tmp_path)
    reader, frames = Reader(ring, me=1), []
    for start in range(0, SLOTS, MAX_BATCH):
        ring.publish([(5, 0, 4, struct.pack("<I", k)) for k in range(start, start + MAX_BATCH)], sender=2)
    assert ring.head == SLOTS
    ring.store(SLOTS, encode_slot(SLOTS, 1.0, 2, 5, 0, 4, struct.pack("<I", SLOTS)))  # head not moved yet
    assert reader.collect(frames)
    assert reader.dropped == 1 and len(frames) == SLOTS - 1
    with ring.locked():
        ring.move_head(SLOTS + 1)  # the writer finishes its batch
    assert reader.collect(frames)
    assert [struct.unpack("<I", r[4])[0] for r in frames] == list(range(1, SLOTS + 1))
    assert reader.dropped == 1 and len(frames) + reader.dropped == SLOTS + 1
    ring.close()


def test_a_published_slot_that_is_not_valid_yet_is_held_back_not_skipped(channel):
    """What a reader on a weakly ordered CPU may see: the head moved, the slot not yet written
    (or caught mid-write: a bad CRC). It must wait for the slot, not skip it or hand it out."""
    with can.Bus(interface="localcan", channel=channel) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        ring = Ring(bus_directory(channel))  # the bus's own ring file, as a second writer sees it
        tx.send_records([(1, 0, 1, b"a")])
        assert [r[1] for r in rx.recv_records()] == [1]
        head = ring.head
        good = encode_slot(head, 1.0, 7, 2, 0, 1, b"b")
        ring.store(head, good[:20] + bytes(len(good) - 20))  # torn: the CRC fails
        with ring.locked():
            ring.move_head(head + 1)
        assert rx.recv_records() == [] and rx.recv(0.05) is None and rx.frames_dropped == 0
        ring.store(head, good)
        assert [(r[1], r[4]) for r in rx.recv_records()] == [(2, b"b")]
        ring.close()


def test_a_member_that_reads_without_blocking_gets_no_wakeups(channel):
    with can.Bus(interface="localcan", channel=channel) as poller, \
            can.Bus(interface="localcan", channel=channel) as tx:
        for k in range(50):
            tx.send_records([(k, 0, 0, b"")])
        assert len(poller.recv_records()) == 50
        assert tx.wakeups_sent == 0  # nobody was waiting: no wake-up was sent


def _members_waiting(ring) -> int:
    return bytes(ring.waiting).count(1)


def test_a_blocked_receiver_is_woken_by_the_sender_not_by_its_poll_bound(channel, monkeypatch):
    monkeypatch.setattr(localcan, "POLL_BOUND_S", 30.0)  # a lost wake-up would now cost 30 s
    with can.Bus(interface="localcan", channel=channel) as rx, \
            can.Bus(interface="localcan", channel=channel) as tx:
        ring = Ring(bus_directory(channel))
        for k in range(5):
            got = []
            waiter = threading.Thread(target=lambda: got.append(rx.recv(20.0)))
            waiter.start()
            deadline = time.monotonic() + 10.0
            while _members_waiting(ring) == 0 and time.monotonic() < deadline:
                time.sleep(0.001)
            # rx sets its flag, looks once more, then sleeps: a frame sent between the two is found by
            # the look and needs no wake-up. Let it reach the sleep (it would wait 20 s there)
            time.sleep(0.2)
            assert _members_waiting(ring) == 1  # rx waits now
            start = time.monotonic()
            tx.send(can.Message(arbitration_id=0x40 + k, data=b"", is_extended_id=False))
            waiter.join(10.0)
            assert got and got[0].arbitration_id == 0x40 + k
            assert time.monotonic() - start < 5.0
            assert tx.wakeups_sent == k + 1 and _members_waiting(ring) == 0  # no longer waiting
        tx.send(can.Message(arbitration_id=0x50, data=b"", is_extended_id=False))
        assert tx.wakeups_sent == 5 and rx.recv(1.0).arbitration_id == 0x50
        ring.close()


def test_another_ring_layout_is_refused_in_one_line(channel):
    folder = bus_directory(channel)
    (folder / ".ring").write_bytes(b"x" * 100)
    with pytest.raises(can.CanInitializationError, match="another layout"):
        can.Bus(interface="localcan", channel=channel)
    assert [p.name for p in folder.iterdir() if p.name.startswith("m-")] == []


def test_a_ring_of_the_classical_layout_is_refused_in_one_line(channel):
    """OMRLCAN2: 8192 slots of 64 bytes, as omr-rt made them before CAN FD."""
    folder = bus_directory(channel)
    old = bytearray(64 + 1024 + 8192 * 64)
    old[:24] = b"OMRLCAN2" + struct.pack("<IIQ", 8192, 64, 17)
    (folder / ".ring").write_bytes(bytes(old))
    with pytest.raises(can.CanInitializationError,
                       match=r"^localcan: .*\.ring has another layout \(an older omr-rt\?\); stop its members"):
        can.Bus(interface="localcan", channel=channel)


@settings(max_examples=300, deadline=None)
@given(arbitration_id=st.integers(0, 0x1FFFFFFF), extended=st.booleans(), fd=st.booleans(),
       filters=st.lists(st.fixed_dictionaries(
           {"can_id": st.integers(0, 0x1FFFFFFF), "can_mask": st.integers(0, 0x1FFFFFFF)},
           optional={"extended": st.booleans()}), max_size=3))
def test_record_filters_follow_python_cans_rule(arbitration_id, extended, fd, filters):
    """python-can's own filtering (a virtual bus with the filters) decides what passes."""
    channel = "filters-" + uuid.uuid4().hex
    with can.Bus(interface="virtual", channel=channel, can_filters=filters or None) as rx, \
            can.Bus(interface="virtual", channel=channel) as tx:
        tx.send(can.Message(arbitration_id=arbitration_id, is_extended_id=extended, is_fd=fd, data=b""))
        passed = rx.recv(0) is not None
    flags = (FLAG_EXTENDED if extended else 0) | (FLAG_FD if fd else 0)
    assert accepts(filters, arbitration_id, flags) == passed
