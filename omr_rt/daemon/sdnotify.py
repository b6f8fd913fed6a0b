"""systemd's notify protocol (sd_notify(3)) over its Unix datagram socket.

``Type=notify`` services tell systemd READY=1, STATUS=..., WATCHDOG=1 and
STOPPING=1 by sending datagrams to ``$NOTIFY_SOCKET`` (a path, or an abstract
name starting with '@'). Outside systemd (no NOTIFY_SOCKET) every call does
nothing. Sends never block; a failed send is counted, not raised.
"""

from __future__ import annotations

import os
import socket


class Notifier:
    def __init__(self, environ=None):
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self.address = "\0" + address[1:] if address.startswith("@") else address
        self.sock = None
        if self.address:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self.sock.setblocking(False)
        pid = env.get("WATCHDOG_PID")
        usec = int(env.get("WATCHDOG_USEC", "0") or 0)
        self.watchdog_usec = usec if (not pid or int(pid) == os.getpid()) else 0
        self.failures = 0

    @property
    def enabled(self) -> bool:
        return self.sock is not None

    @property
    def watchdog_interval_s(self) -> float:
        """How often to send WATCHDOG=1: half the service's WatchdogSec; 0 if none."""
        return self.watchdog_usec / 2e6

    def send(self, text: str) -> None:
        if self.sock is None:
            return
        try:
            self.sock.sendto(text.encode(), self.address)
        except OSError:
            self.failures += 1

    def ready(self, status: str = "") -> None:
        self.send("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def status(self, status: str) -> None:
        self.send(f"STATUS={status}")

    def watchdog(self) -> None:
        self.send("WATCHDOG=1")

    def stopping(self, status: str = "") -> None:
        self.send("STOPPING=1" + (f"\nSTATUS={status}" if status else ""))

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
