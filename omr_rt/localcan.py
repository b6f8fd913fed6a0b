"""``localcan``: a CAN bus shared by processes, for kernels without SocketCAN.

``can.Bus(interface="localcan", channel="NAME")`` joins bus NAME (registered
through python-can's ``can.interface`` entry point). No root and no network:
each member listens on a Unix ``SOCK_SEQPACKET`` socket in a private directory
(mode 0700) under ``$OMR_LOCALCAN_DIR``, ``$XDG_RUNTIME_DIR/omr-localcan`` or
``/tmp/omr-localcan-<uid>``, and every sender connects to every other member.

How it behaves like a bus
- One order for all: a sender takes an exclusive ``flock`` on the bus, draws the
  next number from a shared counter and sends the frame to every member before
  it lets go. Each receiver merges its connections by that number; because a
  frame is fully queued before the next one is numbered, two drain passes over
  all connections make every frame up to the first pass's highest number safe to
  hand out (see :meth:`LocalCanBus._drain`).
- A slow receiver loses frames instead of blocking the sender: sends never
  block; a full connection drops the frame, and the sender tells the receiver
  how many it lost in the next frame that gets through (``frames_dropped``).
  Connected seqpacket sockets are limited by buffer size, not by
  ``net.unix.max_dgram_qlen`` (10 here), which would drop bursts.
- Members join, leave and crash at any time: the kernel releases a dead
  member's lock; a sender that finds a socket file nobody listens on removes it.
- Timestamps are set on reception (``time.time()``); ``receive_own_messages``
  echoes a member's own frames, in bus order.
- ``busy_poll_us`` (default 0) spins that long before a receive blocks: lower
  latency for a burnt core, as SocketCAN's busy polling.
"""

from __future__ import annotations

import fcntl
import heapq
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
from pathlib import Path

import can
from can import BusABC, Message

RECORD = struct.Struct("<QIIBB8s")  # seq, lost_before, arbitration_id, flags, dlc, data
FLAG_EXTENDED, FLAG_RTR, FLAG_ERROR = 1, 2, 4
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


class LocalCanBus(BusABC):
    """A python-can bus over Unix sockets; see the module docstring."""

    def __init__(self, channel: str = "omr", can_filters=None, receive_own_messages: bool = False,
                 busy_poll_us: float = 0.0, **kwargs):
        self.channel = str(channel)
        self.channel_info = f"localcan:{self.channel}"
        self.receive_own_messages = receive_own_messages
        self.frames_dropped = 0  # frames meant for us that a full buffer lost
        self._dir = bus_directory(self.channel)
        self._lock_fd = os.open(self._dir / ".lock", os.O_RDWR | os.O_CREAT, 0o600)
        seq_fd = os.open(self._dir / ".seq", os.O_RDWR | os.O_CREAT, 0o600)
        try:
            if os.fstat(seq_fd).st_size < 8:
                os.ftruncate(seq_fd, 8)
            self._seq = mmap.mmap(seq_fd, 8)
        finally:
            os.close(seq_fd)
        self._name = f"m-{os.getpid()}-{secrets.token_hex(4)}.sock"
        self._listen = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._listen.bind(str(self._dir / self._name))
        self._listen.listen(64)
        self._listen.setblocking(False)
        self._out: dict[str, socket.socket] = {}  # peers we send to, by file name
        self._lost: dict[str, int] = {}  # frames a peer lost, not yet reported to it
        self._in: dict[int, socket.socket] = {}  # peers that send to us, by fd
        self._dir_mtime = -1
        self._heap: list = []  # (seq, Message) read but not yet handed out
        self._safe_upto = -1  # frames with seq <= this are in order and may be handed out
        self._max_read = -1  # highest seq read so far
        self._recv_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._listen_fd = self._listen.fileno()
        self._poller = select.epoll()
        self._poller.register(self._listen_fd, select.EPOLLIN)
        self._waiter = select.poll()  # one fd that is readable when any connection is
        self._waiter.register(self._poller.fileno(), select.POLLIN)
        self._busy_poll_s = float(busy_poll_us) * 1e-6
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # -- sending -----------------------------------------------------------------

    def _refresh_peers(self) -> None:
        mtime = os.stat(self._dir).st_mtime_ns
        if mtime == self._dir_mtime:
            return
        self._dir_mtime = mtime
        present = {n for n in os.listdir(self._dir) if n.startswith("m-") and n != self._name}
        for gone in set(self._out) - present:
            self._out.pop(gone).close()
            self._lost.pop(gone, None)
        for name in present - set(self._out):
            conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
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
            except BlockingIOError:
                conn.close()  # its accept queue is full; try again on the next change
                self._dir_mtime = -1
                continue
            self._out[name] = conn
            self._lost[name] = 0

    def send(self, msg: Message, timeout=None) -> None:
        self.send_batch((msg,))

    def send_batch(self, messages) -> None:
        """Send frames back to back, in order, under one hold of the bus lock.

        Not part of python-can's BusABC; the hardware layer uses it where a bus has it.
        """
        records = []
        for msg in messages:
            if msg.is_fd or len(msg.data) > 8:
                raise can.CanOperationError("localcan carries classical CAN frames (at most 8 data bytes)")
            flags = (FLAG_EXTENDED if msg.is_extended_id else 0) | (FLAG_RTR if msg.is_remote_frame else 0) \
                | (FLAG_ERROR if msg.is_error_frame else 0)
            data = bytes(msg.data)
            records.append((msg, flags, msg.dlc if msg.is_remote_frame else len(data), data))
        with self._send_lock:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX)
            try:
                first = int.from_bytes(self._seq[:8], "little")
                self._seq[:8] = (first + len(records)).to_bytes(8, "little")
                self._refresh_peers()
                for offset, (msg, flags, dlc, data) in enumerate(records):
                    self._broadcast(first + offset, msg.arbitration_id, flags, dlc, data)
            finally:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
        if self.receive_own_messages:
            now = time.time()
            with self._recv_lock:  # in order after the next drain, like any frame
                for offset, (msg, _, dlc, data) in enumerate(records):
                    echo = Message(timestamp=now, arbitration_id=msg.arbitration_id,
                                   is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                                   is_error_frame=msg.is_error_frame, dlc=dlc, data=data,
                                   channel=self.channel, is_rx=False)
                    heapq.heappush(self._heap, (first + offset, echo))
                self._max_read = max(self._max_read, first + len(records) - 1)

    def _broadcast(self, seq: int, arbitration_id: int, flags: int, dlc: int, data: bytes) -> None:
        """One numbered frame to every peer; called with the bus lock held."""
        record = RECORD.pack(seq, 0, arbitration_id, flags, dlc, data)
        broken = []
        for name, conn in self._out.items():
            lost = self._lost[name]
            try:
                conn.send(record if not lost else RECORD.pack(seq, lost, arbitration_id, flags, dlc, data))
                self._lost[name] = 0
            except BlockingIOError:
                self._lost[name] = lost + 1
            except OSError:
                broken.append(name)  # the peer left or died
        for name in broken:
            self._out.pop(name).close()
            self._lost.pop(name, None)

    # -- receiving -----------------------------------------------------------------

    def _accept(self) -> list[int]:
        accepted = []
        while True:
            try:
                conn, _ = self._listen.accept()
            except BlockingIOError:
                return accepted
            conn.setblocking(False)
            self._in[conn.fileno()] = conn
            self._poller.register(conn, select.EPOLLIN)
            accepted.append(conn.fileno())

    def _drain(self, timeout_s: float) -> bool:
        """Read every queued frame from the connections that are readable; True if any was."""
        ready = self._poller.poll(timeout_s)
        if not ready:
            return False
        now = time.time()
        heap, push, unpack, listen_fd = self._heap, heapq.heappush, RECORD.unpack, self._listen_fd
        fds = [fd for fd, _ in ready if fd != listen_fd]
        if len(fds) < len(ready):
            fds += self._accept()  # a pass is complete only if it reads new peers too
        for fd in fds:
            conn = self._in.get(fd)
            if conn is None:
                continue
            while True:
                try:
                    raw = conn.recv(64)
                except BlockingIOError:
                    break
                except OSError:
                    raw = b""
                if not raw:  # the peer left
                    self._poller.unregister(fd)
                    del self._in[fd]
                    conn.close()
                    break
                seq, lost, arbitration_id, flags, dlc, data = unpack(raw)
                self.frames_dropped += lost
                is_rtr = bool(flags & FLAG_RTR)
                push(heap, (seq, Message(timestamp=now, arbitration_id=arbitration_id,
                                         is_extended_id=bool(flags & FLAG_EXTENDED), is_remote_frame=is_rtr,
                                         is_error_frame=bool(flags & FLAG_ERROR), dlc=dlc,
                                         data=b"" if is_rtr else data[:dlc], channel=self.channel,
                                         is_rx=True)))
                if seq > self._max_read:
                    self._max_read = seq
        return True

    def _drain_pass(self) -> None:
        """One complete drain; what was read before it is then in order and may be handed out:
        any frame numbered lower was queued before those, so this pass has read it."""
        before = self._max_read
        self._drain(0)
        self._safe_upto = before

    def _recv_internal(self, timeout):
        deadline = None if timeout is None else time.monotonic() + timeout
        heap = self._heap
        with self._recv_lock:
            while True:
                if heap and heap[0][0] <= self._safe_upto:
                    return heapq.heappop(heap)[1], False
                self._drain_pass()
                if heap:
                    continue
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None, False
                if self._busy_poll_s:
                    spin_end = time.monotonic() + min(self._busy_poll_s, remaining or self._busy_poll_s)
                    while time.monotonic() < spin_end and not self._drain(0):
                        pass
                    if heap:
                        continue
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0:
                        return None, False
                self._recv_lock.release()
                try:  # wait without holding the lock, so that send() may echo meanwhile
                    self._waiter.poll(None if remaining is None else remaining * 1000.0)
                finally:
                    self._recv_lock.acquire()

    def recv_batch(self) -> list:
        """Every frame that has arrived, in bus order, without blocking.

        Not part of python-can's BusABC: the hardware layer drains a tick's
        frames with one call where a bus has it. Filters apply as in recv().
        """
        heap, out = self._heap, []
        with self._recv_lock:
            for _ in range(2):  # two complete passes make everything read before them safe
                self._drain_pass()
                while heap and heap[0][0] <= self._safe_upto:
                    msg = heapq.heappop(heap)[1]
                    if self._filters is None or self._matches_filters(msg):
                        out.append(msg)
        return out

    # -- lifecycle --------------------------------------------------------------

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        try:
            os.unlink(self._dir / self._name)
        except FileNotFoundError:
            pass
        for conn in list(self._out.values()) + list(self._in.values()) + [self._listen]:
            conn.close()
        self._poller.close()
        self._out.clear()
        self._in.clear()
        self._seq.close()
        os.close(self._lock_fd)

    @staticmethod
    def _detect_available_configs():
        return [{"interface": "localcan", "channel": "omr"}]

