"""The loop's end of the command server (:mod:`omr_rt.commands.server`): commands in, state out.

:class:`CommandLink` forks the server process with the listening socket and
keeps a ``SOCK_SEQPACKET`` socketpair to it. ``poll`` (once per tick, after
the write) takes what the server accepted, already packed, and the log
entries of every request, which go to the logger as they came; ``publish``
sends the loop's state. Neither blocks: a poll with nothing to read is one
``poll(2)``, a state the server cannot take now is dropped (the next one
follows soon).
"""

from __future__ import annotations

import os
import select
import socket
import sys

from ..children import reap
from ..commands.protocol import Command, Status, pack_status, unpack
from ..commands.server import TO_LOG, TO_LOOP, open_listener, server_main, socket_path


class CommandLink:
    def __init__(self, config, background_cpus):
        self.path = socket_path(config.commands.socket)
        listener = open_listener(self.path, config.commands.group)
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        sys.stdout.flush(), sys.stderr.flush()
        self.pid = os.fork()
        if self.pid == 0:  # the command server
            ours.close()
            code = 1
            try:
                code = server_main(listener, theirs, config, background_cpus)
            finally:
                os._exit(code)
        listener.close()
        theirs.close()
        ours.setblocking(False)
        self.sock = ours
        self._readable = select.poll()
        self._readable.register(ours.fileno(), select.POLLIN)
        # one message at the most (a packed path of MAX_WAYPOINTS is a third of it), allocated once:
        # recv(n) would allocate n bytes per message, in the loop
        self._buffer = bytearray(1 << 20)
        self._view = memoryview(self._buffer)
        self.log_entries: list[bytes] = []  # JSON of requests and answers, for /omr/commands
        self.closed = False  # the server is gone

    def poll(self) -> list[Command]:
        """The commands accepted since the last poll, in order. Real-time safe."""
        out, buffer, view = [], self._buffer, self._view
        while self._readable.poll(0):
            try:
                size = self.sock.recv_into(buffer)
            except BlockingIOError:
                break
            except OSError:
                size = 0
            if not size:
                self.closed = True
                self._readable.unregister(self.sock.fileno())
                break
            if buffer[0] == TO_LOOP[0]:
                out.append(unpack(view[1:size]))  # numbers out: nothing keeps the buffer
            elif buffer[0] == TO_LOG[0]:
                self.log_entries.append(bytes(view[1:size]))
        return out

    def publish(self, status: Status) -> None:
        """The loop's state to the server, if it can take it now."""
        try:
            self.sock.send(pack_status(status))
        except (BlockingIOError, OSError):
            pass

    def close(self, timeout_s: float = 5.0) -> None:
        """End the server (it sees the link close) and reap it."""
        self.sock.close()
        reap(self.pid, timeout_s)
