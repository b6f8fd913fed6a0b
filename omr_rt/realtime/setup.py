"""Real-time set-up of a process, and absolute-deadline sleeping, for Linux loops.

Each set-up step is tried where the system allows it and reported as a warning
where it does not (no root, no CAP_SYS_NICE, not Linux). Figures measured on
the project's machines are in the README's timing section.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2
_libc = None


def libc():
    global _libc
    if _libc is None:
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    return _libc


def set_timer_slack(ns: int) -> str | None:
    """prctl(PR_SET_TIMERSLACK): sleeps end within ``ns`` of their deadline (default 50 us)."""
    try:
        if libc().prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) != 0:
            return f"timer slack not set: {os.strerror(ctypes.get_errno())}"
    except (OSError, AttributeError) as exc:
        return f"timer slack not set: {exc}"
    return None


def set_fifo(priority: int) -> str | None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f"SCHED_FIFO {priority} not available ({exc.strerror if isinstance(exc, OSError) else exc}); running SCHED_OTHER"
    return None


def resolve_cpus(cpus) -> set[int]:
    """CPU numbers with negative ones counted from the end ([-1]: the last CPU)."""
    count = os.cpu_count() or 1
    return {c % count if c < 0 else c for c in cpus}


def set_affinity(cpus) -> str | None:
    try:
        os.sched_setaffinity(0, resolve_cpus(cpus))
    except (OSError, AttributeError, ValueError) as exc:
        return f"CPU affinity {sorted(cpus)} not set: {exc}"
    return None


def lock_memory() -> str | None:
    try:
        if libc().mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            return f"mlockall failed: {os.strerror(ctypes.get_errno())}"
    except (OSError, AttributeError) as exc:
        return f"mlockall failed: {exc}"
    return None


def background_cpus(loop_cpus) -> set[int]:
    """The CPUs for background work: all but the loop's (negative: from the end), unless that leaves none."""
    every = set(range(os.cpu_count() or 1))
    return (every - resolve_cpus(loop_cpus)) or every


BACKGROUND_NICE = 10


def run_in_background(cpus) -> None:
    """This process as a background job (the logger, the live view) on ``cpus`` (not the loop's: its
    work would evict the loop's code and data from the caches while the loop sleeps): SCHED_BATCH,
    so that a wake-up never preempts the simulator or another process that holds the bus lock, at
    nice ``BACKGROUND_NICE``, so that it yields to ordinary work yet still gets about a tenth of a
    CPU beside a busy process (SCHED_IDLE got none, and the log was lost). Where the system
    refuses, it runs as it is."""
    for step in (lambda: os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0)),
                 lambda: os.setpriority(os.PRIO_PROCESS, 0, BACKGROUND_NICE),
                 lambda: os.sched_setaffinity(0, cpus)):
        try:
            step()
        except (OSError, AttributeError):
            pass


def set_up(timer_slack_ns: int, cpu_affinity=(), lock: bool = False, fifo_priority: int = 0) -> list[str]:
    """Every step the configuration asks for, in order; the warnings of those the system refused."""
    steps = [set_timer_slack(timer_slack_ns)]
    if cpu_affinity:
        steps.append(set_affinity(cpu_affinity))
        if (os.cpu_count() or 1) < 2:
            steps.append("one CPU: the logger and the command server share the loop's CPU")
    if lock:
        steps.append(lock_memory())
    if fifo_priority:
        steps.append(set_fifo(fifo_priority))
    return [warning for warning in steps if warning]


def freeze_garbage_collection() -> None:
    """Move everything allocated so far out of the collector's sight and stop
    automatic collections: a full collection can pause a loop for milliseconds.
    The loop calls :func:`gc.collect` itself where it can afford to (never in a tick)."""
    gc.collect()
    gc.freeze()
    gc.disable()


def sleep_until(deadline: float) -> None:
    """Sleep until about ``deadline`` (time.monotonic() [s]); returns at once if it passed.

    Sleeping alone ends 50-500 us late here (timer slack, wake-up); the daemon
    sleeps to ``spin_s`` before its deadline and spins the rest, which with
    SCHED_FIFO gave a lateness p99 of about 5-75 us on the project's machines.
    """
    remaining = deadline - time.monotonic()
    if remaining > 0:
        time.sleep(remaining)
