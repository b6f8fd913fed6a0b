"""The daemon's logger: a child process that turns tick records into MCAP.

The control loop must not pay for JSON encoding, compression or disk writes,
so it hands each tick's records to this process over a ``SOCK_SEQPACKET``
socketpair (atomic messages; non-blocking, never waits). The child encodes and
writes them with :class:`~omr_rt.logs.writer.LogWriter`, rotates files by size or
time, and finishes the file when the loop closes the socket -- also when the
daemon is killed, since the kernel closes the socket then. It ignores SIGINT
and SIGTERM: the daemon decides when logging ends.

The records are those of :mod:`omr_rt.logs.layout`, pickled a tick's batch at a
time; :data:`WRITERS` turns each kind into messages (a new record kind joins by
an entry there). If the logger falls behind, batches wait in a bounded backlog
(:data:`BACKLOG_BATCHES`); past it the oldest are dropped and counted, never
waited for -- except in lockstep, where nothing is real time and the loop waits
for the logger instead (``blocking``).

Before each file it opens, and every :data:`RETENTION_CHECK_S`, the logger
removes old files per ``[logging] keep_bytes`` and ``keep_days``
(:mod:`omr_rt.logs.retention`), with an event saying what it removed.
"""

from __future__ import annotations

import collections
import json
import os
import pickle
import select
import signal
import socket
import sys
import time
from pathlib import Path

from ..children import reap
from ..errors import LogError
from ..realtime.setup import background_cpus, run_in_background
from . import layout, retention
from .tee import LIVE_METADATA, Tee
from .layout import (COMMAND, COMMANDS_TOPIC, EVENT, EVENTS_TOPIC, FRAMES_RECEIVED, FRAMES_SENT, METADATA, RUN_METADATA,
                     RX_TOPIC, STATE, STATE_TOPIC, TIMING, TIMING_TOPIC, TX_TOPIC, state_message)
from .writer import LogWriter

BACKLOG_BATCHES = 10_000  # about 10 s of ticks at 1 kHz before records are dropped
BLOCK_TIMEOUT_S = 10.0  # blocking hand-over: a logger stuck this long is treated as in real time
RETENTION_CHECK_S = 60.0


def log_path(folder: str | Path, start: float, index: int = 0, explicit: str | None = None) -> Path:
    """logs/omr-YYYYmmdd-HHMMSS.mcap (or the explicit name), -001, -002 ... when rotated."""
    if explicit:
        base = Path(explicit)
    else:
        base = Path(folder) / time.strftime("omr-%Y%m%d-%H%M%S.mcap", time.localtime(start))
    return base if index == 0 else base.with_name(f"{base.stem}-{index:03d}{base.suffix}")


class _Files:
    """The file being written, the rotation to the next, and the retention of the old ones."""

    def __init__(self, folder, explicit, config_source, config_text, chunk_interval_s, rotate_bytes, rotate_s,
                 run_info, encoding="json", keep_bytes=0, keep_days=0.0):
        self.folder, self.explicit, self.run_info = folder, explicit, run_info
        self.config_source, self.config_text = config_source, config_text
        self.chunk_interval_s, self.rotate_bytes, self.rotate_s = chunk_interval_s, rotate_bytes, rotate_s
        self.encoding, self.keep_bytes, self.keep_days = encoding, keep_bytes, keep_days
        self.start = time.time()
        self.index = 0
        self.writer = self._open()

    def _open(self) -> LogWriter:
        writer = LogWriter(log_path(self.folder, self.start, self.index, self.explicit), self.chunk_interval_s,
                           encoding=self.encoding)
        writer.add_config(self.config_source, self.config_text)
        writer.add_metadata(RUN_METADATA, self.run_info)
        self.opened = self.checked = time.monotonic()
        self._retain(writer)
        return writer

    def _retain(self, writer: LogWriter) -> None:
        """Remove old files per keep_bytes and keep_days; an event in ``writer`` if any went."""
        now = time.time()
        removed, errors = retention.apply(self.folder, writer.path, self.keep_bytes, self.keep_days,
                                          writer.bytes_written(), now)
        if removed or errors:
            detail = retention.describe(removed, errors, self.keep_bytes, self.keep_days, now)
            writer.add(EVENTS_TOPIC, time.time_ns(), {"t": now - self.start, "level": "warning" if errors else "info",
                                                      "event": "log-retention", "detail": detail})

    def maybe_rotate(self) -> None:
        w = self.writer
        if (self.rotate_bytes and w.bytes_written() >= self.rotate_bytes) or \
                (self.rotate_s and time.monotonic() - self.opened >= self.rotate_s):
            w.finish()
            self.index += 1
            self.writer = self._open()
        elif time.monotonic() - self.checked >= RETENTION_CHECK_S:
            self.checked = time.monotonic()
            self._retain(w)


def _frames_received(writer: LogWriter, rec) -> None:
    writer.add_frames(RX_TOPIC, rec[1])


def _frames_sent(writer: LogWriter, rec) -> None:
    writer.add_frames(TX_TOPIC, rec[1], rec[2])


def _state(writer: LogWriter, rec) -> None:
    s = layout.decode(rec)
    writer.add(STATE_TOPIC, s.wall_ns, state_message(s.t, s.q, s.qdot, s.q_d, s.qdot_d, s.qddot_d, s.tau, s.tau_ct,
                                                     s.tau_lv, s.f, s.a))


def _timing(writer: LogWriter, rec) -> None:
    timing = layout.decode(rec)
    writer.add(TIMING_TOPIC, timing.wall_ns, {"tick": timing.tick, "wake_latency_us": timing.wake_latency_us,
                                              "compute_us": timing.compute_us, "missed": timing.missed,
                                              "data_age_us": timing.data_age_us})


def _event(writer: LogWriter, rec) -> None:
    e = layout.decode(rec)
    writer.add(EVENTS_TOPIC, e.wall_ns, {"t": e.t, "level": e.level, "event": e.event, "detail": e.detail})


def _metadata(writer: LogWriter, rec) -> None:
    writer.add_metadata(rec[1], rec[2])


def _command(writer: LogWriter, rec) -> None:
    entry = json.loads(rec[2])
    writer.add(COMMANDS_TOPIC, entry["wall_ns"], {"t": rec[1], "source": entry["source"],
                                                  "command": entry["command"], "answer": entry["answer"]})


def _board(writer: LogWriter, rec) -> None:
    b = layout.decode(rec)
    writer.add(layout.BOARDS_TOPIC, b.wall_ns, layout.board_message(b.t, b.node, b.values))


# record kind -> how it is written: a new kind of record (and its channel) joins here
WRITERS = {FRAMES_RECEIVED: _frames_received, FRAMES_SENT: _frames_sent, STATE: _state, TIMING: _timing,
           EVENT: _event, METADATA: _metadata, COMMAND: _command, layout.BOARD: _board}


def write_records(writer: LogWriter, records) -> None:
    """Write handed-over records (tuples of :mod:`omr_rt.logs.layout`) to their channels."""
    writers = WRITERS
    for rec in records:
        writers[rec[0]](writer, rec)


def logger_main(sock: socket.socket, files_args: tuple, loop_cpus=(), tee: Tee | None = None) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    run_in_background(background_cpus(loop_cpus))  # never compete with the loop, nor run on its CPU
    files = _Files(*files_args)
    try:
        while True:
            data = sock.recv(1 << 20)
            if not data:
                break
            write_records(files.writer, pickle.loads(data))
            if tee is not None:  # the live server's copy, after the log's
                tee.send(data)
            files.maybe_rotate()
    except (OSError, LogError) as exc:
        # e.g. the disk is full: the file keeps its complete chunks; the loop goes on without us
        print(f"omr-rt: logger: stopped writing {files.writer.path}: {getattr(exc, 'strerror', None) or exc}",
              file=sys.stderr)
        return 1
    try:
        if tee is not None:
            tee.close()
            files.writer.add_metadata(LIVE_METADATA, tee.counts())
        files.writer.finish()
    except OSError as exc:
        print(f"omr-rt: logger: cannot finish {files.writer.path}: {exc.strerror}", file=sys.stderr)
        return 1
    return 0


class HandOver:
    """The loop's end of a socket to another process: ``add`` records during a tick, ``flush``
    once per tick. Never blocks by default: a batch the socket cannot take now waits in a
    backlog of at most ``capacity`` batches; past that the oldest is dropped and counted.
    Real-time safe (one pickle and at most a few non-blocking sends per flush).

    ``blocking`` (lockstep, where no deadline is real): ``flush`` waits until the peer has
    taken every batch, so nothing is dropped however slow the peer; a peer that takes
    nothing for ``block_timeout_s`` is not waited for again in that flush."""

    def __init__(self, sock: socket.socket, capacity: int = BACKLOG_BATCHES, blocking: bool = False,
                 block_timeout_s: float = BLOCK_TIMEOUT_S):
        sock.setblocking(False)
        self.sock = sock
        self.capacity = capacity
        self.blocking, self.block_timeout_s = blocking, block_timeout_s
        self.pending: list = []
        self.backlog: collections.deque = collections.deque()
        self.dropped_batches = 0
        self.batches = 0  # handed over
        self.waits = 0  # blocking flushes that had to wait for the peer
        self.failed = False  # the peer is gone (it could not write, or died)

    def add(self, record) -> None:
        self.pending.append(record)

    def flush(self) -> None:
        """Hand the pending records over (without blocking, unless ``blocking``)."""
        if self.pending:
            self.backlog.append(pickle.dumps(self.pending, protocol=pickle.HIGHEST_PROTOCOL))
            self.pending = []
            if self.blocking:
                self._send_all()
            if len(self.backlog) > self.capacity:
                self.backlog.popleft()
                self.dropped_batches += 1
        self._send_ready()

    def _send_ready(self) -> bool:
        """Send from the backlog until the socket is full; True if the backlog is empty."""
        while self.backlog:
            try:
                self.sock.send(self.backlog[0])
            except BlockingIOError:
                return False
            except OSError:
                self.failed = True
                self.dropped_batches += len(self.backlog)
                self.backlog.clear()
                return True
            self.backlog.popleft()
            self.batches += 1
        return True

    def _send_all(self) -> None:
        """Wait while the peer takes the backlog (it makes progress at least every block_timeout_s)."""
        poller = None
        while not self._send_ready():
            if poller is None:
                poller = select.poll()
                poller.register(self.sock, select.POLLOUT)
                self.waits += 1
            if not poller.poll(self.block_timeout_s * 1000):
                return  # the peer took nothing for that long: back to the backlog's rules

    def drain(self, timeout_s: float) -> None:
        """Flush until the backlog is empty or ``timeout_s`` has passed (not for the loop)."""
        self.flush()
        deadline = time.monotonic() + timeout_s
        while self.backlog and time.monotonic() < deadline:
            time.sleep(0.005)
            self.flush()


CLOSE_TIMEOUT_S = 30.0  # [s] for the logger to take the backlog and finish the file at the end


class LogClient(HandOver):
    """Forks the logger process and hands it the loop's records."""

    def __init__(self, folder, explicit, config_source, config_text, chunk_interval_s=1.0,
                 rotate_bytes=0, rotate_s=0.0, run_info=None, loop_cpus=(), encoding="cdr", keep_bytes=0,
                 keep_days=0.0, blocking=False, tee: socket.socket | None = None):
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.first_path = log_path(folder, time.time(), 0, explicit)
        try:
            self.first_path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            parent.close(), child.close()
            raise LogError(f"cannot create log folder {self.first_path.parent}: {exc.strerror}") from exc
        args = (folder, explicit, config_source, config_text, chunk_interval_s, rotate_bytes, rotate_s,
                run_info or {}, encoding, keep_bytes, keep_days)
        sys.stdout.flush(), sys.stderr.flush()
        self.pid = os.fork()
        if self.pid == 0:  # the logger
            parent.close()
            code = 1
            try:
                code = logger_main(child, args, loop_cpus, Tee(tee) if tee is not None else None)
            finally:
                os._exit(code)
        child.close()
        if tee is not None:
            tee.close()  # the logger's now
        for size in (4 << 20, 1 << 20, 256 << 10):
            try:
                parent.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)
                break
            except OSError:
                continue
        super().__init__(parent, blocking=blocking)

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> int:
        """Send what is left, close the socket and wait for the logger to finish the file; the
        logger's exit code (0: the file is whole; -9: killed after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        self.drain(timeout_s)
        self.sock.close()
        return reap(self.pid, max(0.0, deadline - time.monotonic()))


def logger_outcome(code: int, path, timeout_s: float = CLOSE_TIMEOUT_S) -> str | None:
    """One line for a logger that did not finish its file (None: it did): what the person who reads
    the summary must know, since the log is what they study the run from."""
    if code == 0:
        return None
    if code == -9:
        return (f"logger: {path} was not finished within {timeout_s:g} s (the logger got no CPU?) and "
                f"was killed: the file holds only its complete chunks (omr-rt replay reads them)")
    return f"logger: ended with exit code {code}: {path} holds only its complete chunks"
