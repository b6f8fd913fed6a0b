"""The localcan ring: frame slots in a file that every member of a bus maps.

This module is the wire alone: how frames are laid out in the shared file, how
a sender publishes them and how a reader collects them. It knows nothing of
python-can, of CAN's rules on lengths and flags (:mod:`.bus` checks those
before it publishes) or of how members wake each other.

The file (``.ring`` in the bus folder; all integers little-endian)::

    0      header, 64 bytes: magic (8 bytes), slots (u32), slot size (u32),
           head = the sequence number of the next frame (u64),
           membership generation (u64), then the send fault: until (f64, seconds
           since the epoch), rate (f32), the token of the member it spares (u32)
    64     MEMBERS "waiting" bytes, one per member slot (their meaning is the bus's)
    1088   SLOTS slots of SLOT_SIZE bytes; frame number n lives in slot n mod SLOTS

A slot: sequence number (u64), send time (f64, seconds since the epoch),
arbitration id (u32), sender token (u32), flags (u8), dlc (u8), data length
(u8), 1 pad byte, data (64 bytes, zero-padded), CRC-32 of those first 92 bytes
(u32); the rest of the slot is spare.

- Publishing (:meth:`Ring.publish`): under the bus lock (an exclusive ``flock``
  on ``.lock``), write each frame of a batch into the next slot, then move the
  head once. Every reader reads the same slots in the same order, so all see one
  order and the same timestamps (the time the batch was "on the wire"). A
  sender that dies half-way has moved no head: its batch is never published,
  and the kernel releases its lock.
- Collecting (:meth:`Reader.collect`): no system call; a reader keeps its
  position and reads the slots up to the head. A slot is taken only if it holds
  the expected sequence number and a good CRC. A slot caught mid-write (or not
  yet visible on a weakly ordered CPU) is held back, never skipped or handed out.
- Lapping: a reader more than SLOTS frames behind has lost the oldest ones; it
  skips them and counts exactly how many (:attr:`Reader.dropped`), as a CAN
  controller's receive FIFO overflows. Nobody waits for a slow reader.
"""

from __future__ import annotations

import contextlib
import fcntl
import mmap
import os
import struct
import time
import zlib
from pathlib import Path

MAGIC = b"OMRLCAN3"  # OMRLCAN2: 64-byte slots of classical frames
SLOTS = 8192  # a power of two: about 0.8 s of a 10k frames/s bus for a reader to fall behind
SLOT_SIZE = 128  # two cache lines: a CAN FD frame
MAX_DATA = 64  # data bytes a slot holds
HEADER = struct.Struct("<8sIIQQ")
HEADER_SIZE = 64
MEMBERS = 1024  # member slots: one "waiting" byte each, after the header
MEMBERS_AT = HEADER_SIZE
SLOTS_AT = HEADER_SIZE + MEMBERS
HEAD_AT, GENERATION_AT, SEND_FAULT_AT = 16, 24, 32
SEND_FAULT = struct.Struct("<dfI")  # until [s since the epoch], rate [0..1], the member it spares
MAX_BATCH = 256  # frames in one publish: a batch must never lap the ring
FRAME = struct.Struct("<QdIIBBBx")  # a slot's fields before its data
BODY = struct.Struct("<QdIIBBBx64s")  # what the CRC covers
SLOT_USED = BODY.size + 4
CRC_RESIDUE = 0x2144DF1C  # zlib.crc32(body + crc32(body) as 4 little-endian bytes), for every body
FILE_SIZE = SLOTS_AT + SLOTS * SLOT_SIZE
_U64 = struct.Struct("<Q")
_LOCK_NOW = fcntl.LOCK_EX | fcntl.LOCK_NB
_LOCK_SPIN_S = 200e-6  # then block: the holder was descheduled


class LayoutError(Exception):
    """The ring file has another layout (another version of omr-rt made it)."""


def encode_slot(seq: int, stamp: float, sender: int, arbitration_id: int, flags: int, dlc: int,
                data: bytes) -> bytes:
    """The bytes of one slot holding frame number ``seq`` sent at ``stamp`` [s]."""
    body = BODY.pack(seq, stamp, arbitration_id, sender, flags, dlc, len(data), data)
    return body + zlib.crc32(body).to_bytes(4, "little")


def _map(path: Path) -> mmap.mmap:
    """Map the ring file, creating it if it is new; called with the bus lock held."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        existing = os.fstat(fd).st_size
        if existing == 0:
            os.ftruncate(fd, FILE_SIZE)
        shared = mmap.mmap(fd, FILE_SIZE) if existing in (0, FILE_SIZE) else None
    finally:
        os.close(fd)
    if existing == 0:
        shared[:HEADER.size] = HEADER.pack(MAGIC, SLOTS, SLOT_SIZE, 0, 0)
    if shared is None or HEADER.unpack_from(shared)[:3] != (MAGIC, SLOTS, SLOT_SIZE):
        if shared is not None:
            shared.close()
        raise LayoutError(f"{path} has another layout (an older omr-rt?)")
    return shared


class Ring:
    """The ring of bus folder ``folder`` (``.ring`` and ``.lock``), created if missing.

    ``waiting`` is the writable view of the MEMBERS member bytes."""

    def __init__(self, folder: Path):
        self.path = Path(folder) / ".ring"
        self._lock_fd = os.open(Path(folder) / ".lock", os.O_RDWR | os.O_CREAT, 0o600)
        try:
            with self.locked():
                self._shared = _map(self.path)
        except BaseException:
            os.close(self._lock_fd)
            raise
        self.waiting = memoryview(self._shared)[MEMBERS_AT:MEMBERS_AT + MEMBERS]

    # -- the bus lock ------------------------------------------------------------

    def lock(self) -> None:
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

    def unlock(self) -> None:
        fcntl.flock(self._lock_fd, fcntl.LOCK_UN)

    @contextlib.contextmanager
    def locked(self):
        self.lock()
        try:
            yield self
        finally:
            self.unlock()

    # -- the header --------------------------------------------------------------

    @property
    def head(self) -> int:
        """The sequence number of the next frame to be published."""
        return _U64.unpack_from(self._shared, HEAD_AT)[0]

    def move_head(self, head: int) -> None:
        """Publish every frame before ``head``; call with the lock held, after the slots are written."""
        _U64.pack_into(self._shared, HEAD_AT, head)

    @property
    def generation(self) -> int:
        """The membership generation: bumped whenever a member joins or leaves."""
        return _U64.unpack_from(self._shared, GENERATION_AT)[0]

    def bump_generation(self) -> None:
        """Call with the lock held."""
        _U64.pack_into(self._shared, GENERATION_AT, self.generation + 1)

    def set_send_fault(self, rate: float, until: float, spared: int) -> None:
        """Make every member's sends but ``spared``'s fail with probability ``rate`` until
        ``until`` [s since the epoch] (rate 0: none), as a full TX queue or a bus that nobody
        acknowledges would. A fault injection for tests."""
        with self.locked():
            SEND_FAULT.pack_into(self._shared, SEND_FAULT_AT, until, rate, spared)

    def send_fault(self) -> tuple[float, float, int]:
        """(rate, until, spared) of the send fault; rate 0 when there is none. No system call."""
        until, rate, spared = SEND_FAULT.unpack_from(self._shared, SEND_FAULT_AT)
        return rate, until, spared

    # -- slots -------------------------------------------------------------------

    def store(self, seq: int, raw: bytes) -> None:
        """Copy ``raw`` (at most SLOT_SIZE bytes) into frame ``seq``'s slot, as a writer does;
        a test writes a torn slot with it."""
        offset = SLOTS_AT + (seq & (SLOTS - 1)) * SLOT_SIZE
        self._shared[offset:offset + len(raw)] = raw

    def publish(self, frames, sender: int) -> float:
        """Publish ``(arbitration_id, flags, dlc, data)`` frames in order under one hold of the
        lock and one move of the head; returns their send time [s since the epoch].

        At most MAX_BATCH frames of at most MAX_DATA bytes (else ValueError, and nothing
        is published); what CAN allows the caller checks. Runs in the real-time loop: no
        allocation beyond the slots' bytes, no blocking beyond the lock."""
        if len(frames) > MAX_BATCH:
            raise ValueError(f"a batch of {len(frames)} frames: at most {MAX_BATCH}")
        shared, pack, crc32, mask, lock_fd = self._shared, BODY.pack, zlib.crc32, SLOTS - 1, self._lock_fd
        try:
            fcntl.flock(lock_fd, _LOCK_NOW)
        except BlockingIOError:
            self.lock()
        try:
            now = time.time()
            head = first = _U64.unpack_from(shared, HEAD_AT)[0]
            for arbitration_id, flags, dlc, data in frames:  # as encode_slot, inlined
                if len(data) > MAX_DATA:  # raised before the head moves: nothing is published
                    raise ValueError(f"a frame of {len(data)} data bytes: a slot holds {MAX_DATA}")
                body = pack(head, now, arbitration_id, sender, flags, dlc, len(data), data)
                offset = SLOTS_AT + (head & mask) * SLOT_SIZE
                shared[offset:offset + SLOT_USED] = body + crc32(body).to_bytes(4, "little")
                head += 1
            if head != first:
                _U64.pack_into(shared, HEAD_AT, head)
        finally:
            fcntl.flock(lock_fd, fcntl.LOCK_UN)
        return now

    def close(self) -> None:
        self.waiting.release()
        self._shared.close()
        os.close(self._lock_fd)


class Reader:
    """One member's place in a ring: it reads the frames published after it was made.
    ``me`` is the sender token its own member publishes with."""

    __slots__ = ("_shared", "me", "pos", "dropped")

    def __init__(self, ring: Ring, me: int):
        self._shared = ring._shared
        self.me = me
        self.pos = ring.head  # the next frame to read
        self.dropped = 0  # frames the ring overwrote before this reader read them

    def collect(self, out: list, own_too: bool = False, with_origin: bool = False) -> bool:
        """Append each frame published since the last call to ``out`` in bus order, as a record
        ``(stamp, arbitration_id, flags, dlc, data)``, or as ``(record, own)`` if
        ``with_origin``; our own member's frames only if ``own_too``. False if a published
        frame is not visible yet (look again soon). No system call, no lock."""
        shared, pos, mask, me = self._shared, self.pos, SLOTS - 1, self.me
        unpack, crc32, used, data_at = FRAME.unpack_from, zlib.crc32, SLOT_USED, FRAME.size
        head = _U64.unpack_from(shared, HEAD_AT)[0]
        if head - pos > SLOTS:  # lapped: those frames are gone
            self.dropped += head - SLOTS - pos
            pos = head - SLOTS
        visible = True
        while pos < head:
            offset = SLOTS_AT + (pos & mask) * SLOT_SIZE
            raw = shared[offset:offset + used]
            seq, stamp, arbitration_id, sender, flags, dlc, length = unpack(raw)
            if seq != pos or crc32(raw) != CRC_RESIDUE:
                head = _U64.unpack_from(shared, HEAD_AT)[0]
                if head - pos >= SLOTS:  # a later lap is overwriting it: that frame is gone
                    self.dropped += 1
                    pos += 1
                    continue
                visible = False  # published, not written yet (or caught mid-write): wait for it
                break
            pos += 1
            own = sender == me
            if own and not own_too:
                continue
            record = (stamp, arbitration_id, flags, dlc, raw[data_at:data_at + length])
            out.append((record, own) if with_origin else record)
        self.pos = pos
        return visible
