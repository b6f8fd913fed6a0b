"""The daemon's child processes (logger, command server, live server): reaping them."""

from __future__ import annotations

import os
import signal
import time


def reap(pid: int, timeout_s: float) -> int:
    """Wait up to ``timeout_s`` [s] for child ``pid`` to end, then SIGKILL it.
    Its exit code (negative: the signal that ended it; -9 if it had to be killed)."""
    deadline = time.monotonic() + timeout_s
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return -9
        time.sleep(0.01)
