"""``localcan``: a CAN bus shared by processes, for kernels without SocketCAN.

``can.Bus(interface="localcan", channel="NAME")`` joins bus NAME (registered
through python-can's ``can.interface`` entry point). No root and no network:
the bus lives in a private directory (mode 0700) under ``$OMR_LOCALCAN_DIR``,
``$XDG_RUNTIME_DIR/omr-localcan`` or ``/tmp/omr-localcan-<uid>``.

How it behaves like a bus
- The wire is a ring of :data:`SLOTS` frame slots in a shared file (``.ring``,
  mapped by every member). A sender takes an exclusive ``flock`` on the bus,
  writes each frame into the next slot with its sequence number, a send
  timestamp and a CRC-32, and advances the ring's head. Every member reads the
  same slots in the same order, so all see one order, and a frame's timestamp is
  the same for all of them (the time it was "on the wire", as a kernel or
  hardware timestamp would be).
- Reading costs no system call: a member keeps its position and reads the slots
  up to the head. A frame is accepted only if its slot holds the expected
  number and a good CRC, so a slot caught mid-write (or reordered by a weakly
  ordered CPU) is never handed out.
- A slow receiver loses frames instead of blocking the sender: the ring laps
  it, and it counts exactly how many it lost (``frames_dropped``), as a CAN
  controller's receive FIFO overflows.
- Waiting: each member binds a Unix datagram socket (``m-PID-TOKEN-SLOT.sock``)
  and owns a "waiting" byte (member slot SLOT) in the ring file. A receiver
  with nothing to read sets its byte, looks once more and blocks in ``poll`` on
  its socket; after each batch a sender sends a one-byte wake-up to the members
  whose byte is set, and to nobody else, so a member that reads without
  blocking (the daemon) costs senders nothing.
- Members join, leave and crash at any time: the kernel releases a dead
  member's lock (a frame half-written by it fails its CRC and is written again
  by the next sender); a sender that finds a socket file nobody listens on
  removes it. Members that join see the frames sent after they joined.
- ``receive_own_messages`` echoes a member's own frames, in bus order.
- ``busy_poll_us`` (default 0) spins that long before a receive blocks: lower
  latency for a burnt core, as SocketCAN's busy polling.

Beyond python-can's ``BusABC``: ``recv_records``/``send_records`` move raw
frame records (see :mod:`omr_rt.canbus.frames`) without building ``can.Message``
objects, for the daemon's real-time path; ``recv_batch``/``send_batch`` do
the same with messages.
"""

from __future__ import annotations

import collections
import fcntl
import mmap
import os
import re
import secrets
import select
import socket
import struct
import tempfile
import threading
import time
import zlib
from pathlib import Path

import can
from can import BusABC, Message

from ..frames import FLAG_RTR, accepts, flags_of, to_message

MAGIC = b"OMRLCAN2"
SLOTS = 8192  # a power of two: about 0.8 s of a 10k frames/s bus for a reader to fall behind
SLOT_SIZE = 64  # one cache line per frame
HEADER = struct.Struct("<8sIIQQ")  # magic, slots, slot size, head (next sequence number), membership generation
HEADER_SIZE = 64
MEMBERS = 1024  # member slots: one "waiting" byte each, after the header
_SLOTS_AT = HEADER_SIZE + MEMBERS
_HEAD_AT, _GENERATION_AT = 16, 24
_U64 = struct.Struct("<Q")
# seq, send time [s], arbitration id, sender token, flags, dlc, data, (2 pad bytes), crc32 of the first 34 bytes
SLOT = struct.Struct("<QdIIBB8s2xI")
BODY = struct.Struct("<QdIIBB8s")
_WAIT_S = 0.05
_MAX_BATCH = 256
_LOCK_NOW = fcntl.LOCK_EX | fcntl.LOCK_NB
_LOCK_SPIN_S = 200e-6  # then block: the holder was descheduled
_CHANNEL_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def bus_directory(channel: str) -> Path:
    """The private folder of bus ``channel`` (created 0700 if missing)."""
    if not _CHANNEL_NAME.match(channel):
        raise can.CanInitializationError(
            f"localcan channel {channel!r}: use 1-64 letters, digits, '_', '.', '-'")
    base = os.environ.get("OMR_LOCALCAN_DIR")
    if not base:
        runtime = os.environ.get("XDG_RUNTIME_DIR")
        base = os.path.join(runtime, "omr-localcan") if runtime and os.path.isdir(runtime) \
            else os.path.join(tempfile.gettempdir(), f"omr-localcan-{os.getuid()}")
    folder = Path(base) / channel
    for path in (Path(base), folder):
        try:
            path.mkdir(mode=0o700, exist_ok=True)
        except OSError as exc:
            raise can.CanInitializationError(f"localcan: cannot create {path}: {exc.strerror}") from exc
        info = path.stat()
        if info.st_uid != os.getuid() or info.st_mode & 0o077:
            raise can.CanInitializationError(
                f"localcan: {path} must be owned by uid {os.getuid()} with mode 0700")
    return folder


def _map_ring(folder: Path) -> mmap.mmap:
    """Map the bus's ring, creating it if this is the first member; called with the bus lock held."""
    path = folder / ".ring"
    size = _SLOTS_AT + SLOTS * SLOT_SIZE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        existing = os.fstat(fd).st_size
        if existing == 0:
            os.ftruncate(fd, size)
        ring = mmap.mmap(fd, size) if existing in (0, size) else None
    finally:
        os.close(fd)
    if existing == 0:
        ring[:HEADER.size] = HEADER.pack(MAGIC, SLOTS, SLOT_SIZE, 0, 0)
    magic, slots, slot_size, _, _ = HEADER.unpack_from(ring) if ring is not None else (b"", 0, 0, 0, 0)
    if (magic, slots, slot_size) != (MAGIC, SLOTS, SLOT_SIZE):
        if ring is not None:
            ring.close()
        raise can.CanInitializationError(
            f"localcan: {path} has another layout (an older omr-rt?); stop its members and remove {folder}")
    return ring


def _member_slot(name: str) -> int:
    """The member slot in a member's socket file name ``m-PID-TOKEN-SLOT.sock``; -1 if not one."""
    parts = name[:-5].split("-") if name.startswith("m-") and name.endswith(".sock") else ()
    return int(parts[3]) if len(parts) == 4 and parts[3].isdigit() and int(parts[3]) < MEMBERS else -1


def _free_member_slot(folder: Path) -> int:
    """The lowest member slot no socket file names; called with the bus lock held."""
    used = {_member_slot(n) for n in os.listdir(folder)}
    for slot in range(MEMBERS):
        if slot not in used:
            return slot
    raise can.CanInitializationError(f"localcan: bus {folder.name} has {MEMBERS} members already")


class LocalCanBus(BusABC):
    """A python-can bus over a shared ring of frames; see the module docstring."""

    def __init__(self, channel: str = "omr", can_filters=None, receive_own_messages: bool = False,
                 busy_poll_us: float = 0.0, **kwargs):
        self.channel = str(channel)
        self.channel_info = f"localcan:{self.channel}"
        self.receive_own_messages = receive_own_messages
        self.frames_dropped = 0  # frames the ring overwrote before this member read them
        self._dir = bus_directory(self.channel)
        self._token = secrets.randbits(32)
        self._lock_fd = os.open(self._dir / ".lock", os.O_RDWR | os.O_CREAT, 0o600)
        self._name = ""
        self._wake = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._out: dict[str, tuple] = {}  # the other members by file name: (wake-up socket, flag offset)
        self._generation = -1  # membership generation our peer list reflects
        self._pending: collections.deque = collections.deque()  # (record, own) read but not handed out
        self._recv_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._busy_poll_s = float(busy_poll_us) * 1e-6
        self._ring = None
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX)
            try:
                self._ring = _map_ring(self._dir)
                slot = _free_member_slot(self._dir)
                self._flag = HEADER_SIZE + slot  # our "waiting" byte
                self._ring[self._flag] = 0
                self._name = f"m-{os.getpid()}-{self._token:08x}-{slot}.sock"
                self._wake.bind(str(self._dir / self._name))
                self._wake.setblocking(False)
                self._pos = _U64.unpack_from(self._ring, _HEAD_AT)[0]  # frames sent from now on
                self._bump_generation()
            finally:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
        except BaseException:
            self._close_resources()
            raise
        self._waiter = select.poll()
        self._waiter.register(self._wake.fileno(), select.POLLIN)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def _bump_generation(self) -> None:
        """Tell the senders that members changed; called with the bus lock held."""
        ring = self._ring
        _U64.pack_into(ring, _GENERATION_AT, _U64.unpack_from(ring, _GENERATION_AT)[0] + 1)

    # -- sending -----------------------------------------------------------------

    def _refresh_peers(self) -> None:
        present = {n for n in os.listdir(self._dir) if _member_slot(n) >= 0 and n != self._name}
        for gone in set(self._out) - present:
            self._out.pop(gone)[0].close()
        for name in present - set(self._out):
            conn = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            conn.setblocking(False)
            try:
                conn.connect(str(self._dir / name))
            except (ConnectionRefusedError, FileNotFoundError):
                conn.close()  # a member that crashed: nobody listens on its file any more
                try:
                    os.unlink(self._dir / name)
                except FileNotFoundError:
                    pass
                continue
            except OSError:
                conn.close()  # not a member of this kind of bus
                continue
            self._out[name] = (conn, HEADER_SIZE + _member_slot(name))

    def send(self, msg: Message, timeout=None) -> None:
        self.send_batch((msg,))

    def send_batch(self, messages) -> None:
        """Send frames back to back, in order, under one hold of the bus lock."""
        records = []
        for msg in messages:
            if msg.is_fd:  # the lengths are checked with the records
                raise can.CanOperationError("localcan carries classical CAN frames (at most 8 data bytes)")
            records.append((msg.arbitration_id, flags_of(msg), msg.dlc,
                            b"" if msg.is_remote_frame else bytes(msg.data)))
        self.send_records(records)

    def _lock_bus(self) -> None:
        """Take the bus lock, spinning while another member holds it.

        A holder keeps it for microseconds; blocking in flock() instead would put the
        CPU to sleep and cost a wake-up (an inter-processor interrupt, tens of
        microseconds in a VM) when it is released."""
        fd, flock, spin_end = self._lock_fd, fcntl.flock, None
        while True:
            try:
                flock(fd, _LOCK_NOW)
                return
            except BlockingIOError:
                now = time.monotonic()
                if spin_end is None:
                    spin_end = now + _LOCK_SPIN_S
                elif now > spin_end:  # a holder that was descheduled: wait in the kernel
                    flock(fd, fcntl.LOCK_EX)
                    return

    def send_records(self, records) -> float:
        """Send ``(arbitration_id, flags, dlc, data)`` records in order; returns their timestamp [s].

        The batch is published at once (one move of the head), so a sender that dies
        half-way publishes none of it."""
        if len(records) > _MAX_BATCH:  # a batch must never lap the ring
            for start in range(0, len(records), _MAX_BATCH):
                now = self.send_records(records[start:start + _MAX_BATCH])
            return now
        for _, _, dlc, data in records:  # all checked before any is sent
            if len(data) > 8 or dlc > 8:
                raise can.CanOperationError("localcan carries classical CAN frames (at most 8 data bytes)")
        ring, token, pack, crc32 = self._ring, self._token, BODY.pack, zlib.crc32
        with self._send_lock:
            if self._is_shutdown:
                raise can.CanOperationError("localcan: the bus is shut down")
            self._lock_bus()
            try:
                now = time.time()
                head = first = _U64.unpack_from(ring, _HEAD_AT)[0]
                for arbitration_id, flags, dlc, data in records:
                    body = pack(head, now, arbitration_id, token, flags, dlc, data)
                    offset = _SLOTS_AT + (head & (SLOTS - 1)) * SLOT_SIZE
                    ring[offset:offset + SLOT.size] = body + b"\0\0" + crc32(body).to_bytes(4, "little")
                    head += 1
                if head != first:
                    _U64.pack_into(ring, _HEAD_AT, head)
                generation = _U64.unpack_from(ring, _GENERATION_AT)[0]
            finally:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            if generation != self._generation:
                self._generation = generation
                self._refresh_peers()
            self._wake_peers()
        return now

    def _wake_peers(self) -> None:
        """A wake-up to every member that waits in poll(); called after the frames are published
        and the bus lock released (a full memory barrier, as is the waiter's drain: see
        :meth:`_recv_internal`)."""
        ring, broken = self._ring, None
        for name, (conn, flag) in self._out.items():
            if not ring[flag]:
                continue  # not waiting: it finds the frames when it next reads
            try:
                conn.send(b"w")
            except BlockingIOError:
                pass  # its queue is full: it has wake-ups pending already
            except OSError:
                broken = (broken or []) + [name]  # it left or died
        for name in broken or ():
            self._out.pop(name)[0].close()

    # -- receiving -----------------------------------------------------------------

    def _collect(self, out, with_origin: bool) -> bool:
        """Append the frames published since the last call to ``out``; False if a published
        frame is not visible yet (try again soon)."""
        ring, pos, token, mask = self._ring, self._pos, self._token, SLOTS - 1
        head = _U64.unpack_from(ring, _HEAD_AT)[0]
        if head - pos > SLOTS:  # lapped: those frames are gone
            self.frames_dropped += head - SLOTS - pos
            pos = head - SLOTS
        own_too, filters, unpack, crc32 = self.receive_own_messages, self._filters, SLOT.unpack, zlib.crc32
        visible = True
        while pos < head:
            offset = _SLOTS_AT + (pos & mask) * SLOT_SIZE
            raw = ring[offset:offset + SLOT.size]
            seq, stamp, arbitration_id, sender, flags, dlc, data, crc = unpack(raw)
            if seq != pos or crc32(raw[:BODY.size]) != crc:
                head = _U64.unpack_from(ring, _HEAD_AT)[0]
                if head - pos >= SLOTS:  # being overwritten by a later lap
                    self.frames_dropped += 1
                    pos += 1
                    continue
                visible = False
                break
            pos += 1
            own = sender == token
            if own and not own_too:
                continue
            if filters and not accepts(filters, arbitration_id, flags):
                continue
            record = (stamp, arbitration_id, flags, dlc, b"" if flags & FLAG_RTR else data[:dlc])
            out.append((record, own) if with_origin else record)
        self._pos = pos
        return visible

    def recv_records(self) -> list:
        """Every frame that has arrived, in bus order, as records, without blocking.
        Filters apply as in recv()."""
        out = []
        with self._recv_lock:
            if self._pending:
                out = [record for record, _ in self._pending]
                self._pending.clear()
            self._collect(out, False)
        return out

    def recv_batch(self) -> list:
        """Every frame that has arrived, in bus order, as messages, without blocking."""
        with self._recv_lock:
            self._collect(self._pending, True)
            out = [to_message(record, self.channel, not own) for record, own in self._pending]
            self._pending.clear()
        return out

    def _drain_wakeups(self) -> None:
        while True:
            try:
                self._wake.recv(64)
            except BlockingIOError:
                return

    def _recv_internal(self, timeout):
        deadline = None if timeout is None else time.monotonic() + timeout
        pending, ring, flag = self._pending, self._ring, self._flag
        with self._recv_lock:
            while True:
                visible = bool(pending) or self._collect(pending, True)
                if pending:
                    record, own = pending.popleft()
                    return to_message(record, self.channel, not own), True
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None, True
                if not visible:
                    time.sleep(0)  # published, not visible yet: look again at once
                    continue
                if self._busy_poll_s:
                    spin_end = time.monotonic() + min(self._busy_poll_s, remaining or self._busy_poll_s)
                    while time.monotonic() < spin_end and not pending:
                        self._collect(pending, True)
                    if pending:
                        continue
                # say we wait, then look again: a sender that publishes after this look sees the
                # flag (the drain's system call orders the two) and wakes us
                ring[flag] = 1
                try:
                    self._drain_wakeups()
                    if not self._collect(pending, True) or pending:
                        continue
                    self._recv_lock.release()
                    wait = _WAIT_S if remaining is None else min(_WAIT_S, max(0.0, remaining))
                    try:  # at most _WAIT_S at a time: a bound on a wake-up lost to memory ordering
                        self._waiter.poll(wait * 1000.0)
                    finally:
                        self._recv_lock.acquire()
                finally:
                    ring[flag] = 0

    # -- lifecycle --------------------------------------------------------------

    def _close_resources(self) -> None:
        for conn, _ in self._out.values():
            conn.close()
        self._wake.close()
        self._out.clear()
        if self._ring is not None:
            self._ring.close()
            self._ring = None
        os.close(self._lock_fd)

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        with self._send_lock, self._recv_lock:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX)
            try:
                try:
                    os.unlink(self._dir / self._name)
                except FileNotFoundError:
                    pass
                self._ring[self._flag] = 0
                self._bump_generation()
            finally:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            self._close_resources()

    @staticmethod
    def _detect_available_configs():
        return [{"interface": "localcan", "channel": "omr"}]
