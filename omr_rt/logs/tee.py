"""The logger's copy of every batch it receives, for another process (the live server).

Never blocks the logger and never costs the log a record: a batch the socket
cannot take now is dropped and counted (``dropped``); a peer that is gone
ends the copying. The count goes into the log as the ``omr_rt.live``
metadata record when the file is finished.
"""

from __future__ import annotations

import socket

LIVE_METADATA = "omr_rt.live"


class Tee:
    def __init__(self, sock: socket.socket):
        sock.setblocking(False)
        self.sock: socket.socket | None = sock
        self.forwarded = 0
        self.dropped = 0

    def send(self, data: bytes) -> None:
        if self.sock is None:
            return
        try:
            self.sock.send(data)
            self.forwarded += 1
        except BlockingIOError:
            self.dropped += 1
        except OSError:  # the live server is gone: the log goes on alone
            self.close()

    def counts(self) -> dict[str, str]:
        return {"forwarded_batches": str(self.forwarded), "dropped_batches": str(self.dropped)}

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
