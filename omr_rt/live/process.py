"""The daemon's handle on the live server process (:mod:`omr_rt.live.server`).

:class:`LiveProcess` makes the socket pair the logger copies its batches
into, forks the live server with one end and keeps the other for the logger
(``logger_end``: hand it to :class:`~omr_rt.logs.logger.LogClient`, which
closes it in the daemon once the logger has it). Forked before the real-time
set-up and before the bus exists, as the logger and the command server are.
foxglove-sdk is imported in the child only: its threads never exist in the
loop's process.
"""

from __future__ import annotations

import os
import socket
import sys
import traceback

from ..children import reap

QUEUE_BYTES = 4 << 20  # about 3 s of batches at 1 kHz (as net.core.wmem_max allows); past it the logger
# drops batches for the view


class LiveProcess:
    def __init__(self, config, background_cpus):
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        for size in (QUEUE_BYTES, 1 << 20):
            try:
                ours.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)
                break
            except OSError:
                continue
        sys.stdout.flush(), sys.stderr.flush()
        self.pid = os.fork()
        if self.pid == 0:  # the live server
            ours.close()
            code = 1
            try:
                from .server import live_main

                code = live_main(theirs, config, background_cpus)
            except BaseException:  # a bug: say it, the daemon runs on without the view
                traceback.print_exc()
            finally:
                os._exit(code)
        theirs.close()
        self.logger_end: socket.socket | None = ours

    def close(self, timeout_s: float = 5.0) -> int | None:
        """Wait for the server to end (it does once the logger's end closes); kill it after ``timeout_s``."""
        if self.logger_end is not None:  # the logger never took it (logging failed to start)
            self.logger_end.close()
            self.logger_end = None
        return reap(self.pid, timeout_s)
