"""``localcan``: a CAN bus shared by processes, for kernels without SocketCAN.

``can.Bus(interface="localcan", channel="NAME")`` joins bus NAME (python-can's
``can.interface`` entry point); it lives in a private folder (mode 0700) under
``$OMR_LOCALCAN_DIR``, ``$XDG_RUNTIME_DIR/omr-localcan`` or
``/tmp/omr-localcan-<uid>``. The wire is the ring of :mod:`.ring` (one order and
one timestamp for all, reads with no system call, loss counted in
``frames_dropped``); this module makes a python-can bus of it:

- Frames: classical CAN (8 data bytes, remote frames, extended ids) and CAN FD
  as vcan carries it (64 bytes, ``is_fd``, ``bitrate_switch``,
  ``error_state_indicator``; a payload padded with zeros to the next length a
  DLC can say). A bad frame raises ``can.CanOperationError``; nothing of its
  batch is sent. Filters follow python-can's rule.
- Waiting: each member binds a Unix datagram socket (``m-PID-TOKEN-SLOT.sock``)
  and owns "waiting" byte SLOT in the ring file. A receiver with nothing to
  read sets it, looks once more and blocks in ``recv``; after each batch a
  sender wakes the members whose byte is set and nobody else (``wakeups_sent``),
  so a member that never blocks (the daemon) costs senders nothing.
- Members join, leave and crash at any time: the kernel releases a dead
  member's lock; a sender removes a socket file nobody listens on.
- ``receive_own_messages`` echoes own frames in bus order (``is_rx`` False);
  ``busy_poll_us`` (default 0) spins that long before a receive blocks.
- Beyond ``BusABC``: ``recv_records``/``send_records`` move frame records
  (:mod:`omr_rt.canbus.frames`) with no ``can.Message``, for the daemon's
  real-time path; ``recv_batch``/``send_batch`` do it with messages.
"""

from __future__ import annotations

import collections
import contextlib
import os
import random
import re
import secrets
import socket
import struct
import tempfile
import threading
import time
from pathlib import Path

import can
from can import BusABC, Message

from ..frames import accepts, flags_of, on_the_wire, to_message
from .ring import MAX_BATCH, MEMBERS, LayoutError, Reader, Ring

POLL_BOUND_S = 0.05  # [s] the longest a receiver sleeps before it looks at the ring again
_TIMEVAL = struct.Struct("@ll")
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
        self.wakeups_sent = 0  # wake-ups this member sent to members waiting for frames
        self._dir = bus_directory(self.channel)
        self._token = secrets.randbits(32)
        self._wake = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._out: dict[str, tuple] = {}  # the other members by file name: (wake-up socket, member slot)
        self._generation = -1  # membership generation our peer list reflects
        self._pending: collections.deque = collections.deque()  # (record, own) read but not handed out
        self._recv_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._busy_poll_s = float(busy_poll_us) * 1e-6
        self._ring = None
        try:
            self._ring = ring = Ring(self._dir)
            with ring.locked():
                self._slot = _free_member_slot(self._dir)  # our "waiting" byte
                ring.waiting[self._slot] = 0
                self._name = f"m-{os.getpid()}-{self._token:08x}-{self._slot}.sock"
                self._wake.bind(str(self._dir / self._name))
                self._reader = Reader(ring, self._token)  # frames sent from now on
                ring.bump_generation()
        except BaseException as exc:
            self._close_resources()
            if isinstance(exc, LayoutError):
                raise can.CanInitializationError(f"localcan: {exc}; stop its members and remove {self._dir}") from exc
            raise
        self._sleep_s = 0.0  # the socket's receive timeout (SO_RCVTIMEO) [s]
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    @property
    def frames_dropped(self) -> int:
        """Frames the ring overwrote before this member read them."""
        return self._reader.dropped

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
                self._out[name] = (conn, _member_slot(name))
            except OSError as exc:  # a member that crashed (nobody listens on it), or not a member
                conn.close()
                if isinstance(exc, (ConnectionRefusedError, FileNotFoundError)):
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(self._dir / name)

    def send(self, msg: Message, timeout=None) -> None:
        self.send_records(((msg.arbitration_id, flags_of(msg), msg.dlc,
                            b"" if msg.is_remote_frame else bytes(msg.data)),))

    def send_batch(self, messages) -> None:
        """Send frames back to back, in order, under one hold of the bus lock."""
        self.send_records([(msg.arbitration_id, flags_of(msg), msg.dlc,
                            b"" if msg.is_remote_frame else bytes(msg.data)) for msg in messages])

    def send_records(self, records) -> float:
        """Send ``(arbitration_id, flags, dlc, data)`` records in order; returns their timestamp [s].

        All are checked before any is sent. A batch is published at once (one move of
        the ring's head, per MAX_BATCH frames), so a sender that dies half-way
        publishes none of it."""
        try:
            records = on_the_wire(records)
        except ValueError as exc:
            raise can.CanOperationError(f"localcan: {exc}") from exc
        ring, token = self._ring, self._token
        rate, until, spared = ring.send_fault()
        if rate and spared != token and time.time() < until and (rate >= 1.0 or random.random() < rate):
            raise can.CanOperationError("[Errno 105] No buffer space available (localcan: a member injects send "
                                        "errors)")
        with self._send_lock:
            if self._is_shutdown:
                raise can.CanOperationError("localcan: the bus is shut down")
            if len(records) <= MAX_BATCH:
                now = ring.publish(records, token)
            else:
                for start in range(0, len(records), MAX_BATCH):
                    now = ring.publish(records[start:start + MAX_BATCH], token)
            generation = ring.generation  # after the lock: a member that joined before our batch shows
            if generation != self._generation:
                self._generation = generation
                self._refresh_peers()
            self._wake_peers()
        return now

    def inject_send_errors(self, rate: float, for_s: float) -> None:
        """Make the other members' sends fail with probability ``rate`` for the next ``for_s``
        seconds (0: stop), as a full TX queue or a bus that nobody acknowledges would; firmware-sim's
        ``send-error`` fault. Ours go through."""
        self._ring.set_send_fault(rate if for_s > 0 else 0.0, time.time() + for_s, self._token)

    def _wake_peers(self) -> None:
        """A wake-up to every member that waits; called after the frames are published
        and the bus lock released (a full memory barrier, as is the waiter's drain: see
        :meth:`_recv_internal`)."""
        waiting, broken = self._ring.waiting, None
        for name, (conn, slot) in self._out.items():
            if not waiting[slot]:
                continue  # not waiting: it finds the frames when it next reads
            try:
                conn.send(b"w")
                self.wakeups_sent += 1
            except BlockingIOError:
                pass  # its queue is full: it has wake-ups pending already
            except OSError:
                broken = (broken or []) + [name]  # it left or died
        for name in broken or ():
            self._out.pop(name)[0].close()

    # -- receiving -----------------------------------------------------------------

    def _collect(self, out, own_too: bool, with_origin: bool) -> bool:
        """As :meth:`Reader.collect`, for the frames that pass the filters."""
        filters = self._filters
        if not filters:
            return self._reader.collect(out, own_too, with_origin)
        arrived = []
        visible = self._reader.collect(arrived, own_too, with_origin)
        for item in arrived:
            record = item[0] if with_origin else item
            if accepts(filters, record[1], record[2]):
                out.append(item)
        return visible

    def recv_records(self) -> list:
        """Every frame that has arrived, in bus order, as records, without blocking.
        Filters apply as in recv()."""
        out = []
        with self._recv_lock:
            if self._pending:
                out = [record for record, _ in self._pending]
                self._pending.clear()
            self._collect(out, self.receive_own_messages, False)
        return out

    def recv_batch(self) -> list:
        """Every frame that has arrived, in bus order, as messages, without blocking."""
        with self._recv_lock:
            self._collect(self._pending, self.receive_own_messages, True)
            out = [to_message(record, self.channel, not own) for record, own in self._pending]
            self._pending.clear()
        return out

    def _drain_wakeups(self) -> None:
        while True:
            try:
                self._wake.recv(64, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return

    def _sleep(self, seconds: float) -> None:
        """Block in recv() until a wake-up comes (taking it) or ``seconds`` pass."""
        if seconds != self._sleep_s:
            usec = max(1, round(seconds * 1e6))  # a timeout of 0 would mean forever
            self._wake.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _TIMEVAL.pack(*divmod(usec, 1_000_000)))
            self._sleep_s = seconds
        try:
            self._wake.recv(64)
        except BlockingIOError:
            pass  # the time is up

    def _recv_internal(self, timeout):
        deadline = None if timeout is None else time.monotonic() + timeout
        pending, waiting, slot = self._pending, self._ring.waiting, self._slot
        collect = self._collect if self._filters else self._reader.collect  # the filters' pass, if any
        with self._recv_lock:
            while True:
                visible = bool(pending) or collect(pending, self.receive_own_messages, True)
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
                        collect(pending, self.receive_own_messages, True)
                    if pending:
                        continue
                # say we wait, then look again: a sender that publishes after this look sees the
                # flag (the drain's system call orders the two) and wakes us
                waiting[slot] = 1
                try:
                    self._drain_wakeups()
                    if not collect(pending, self.receive_own_messages, True) or pending:
                        continue
                    self._recv_lock.release()
                    wait = POLL_BOUND_S if remaining is None else min(POLL_BOUND_S, max(0.0, remaining))
                    try:  # at most POLL_BOUND_S at a time: a bound on a wake-up lost to memory ordering
                        self._sleep(wait)
                    finally:
                        self._recv_lock.acquire()
                finally:
                    waiting[slot] = 0

    # -- lifecycle --------------------------------------------------------------

    def _close_resources(self) -> None:
        for conn, _ in self._out.values():
            conn.close()
        self._out.clear()
        self._wake.close()
        if self._ring is not None:
            self._ring.close()
            self._ring = None

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        with self._send_lock, self._recv_lock:
            with self._ring.locked():
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self._dir / self._name)
                self._ring.waiting[self._slot] = 0
                self._ring.bump_generation()
            self._close_resources()

    @staticmethod
    def _detect_available_configs():
        return [{"interface": "localcan", "channel": "omr"}]
