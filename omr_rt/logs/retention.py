"""Log retention: ``[logging] keep_bytes`` and ``keep_days`` remove the oldest finished files.

A daemon that logs for ever would fill its disk. Before each file it opens, the
logger process removes, oldest first (by modification time), the log files of
the folder that are older than ``keep_days`` or that take the folder's logs
past ``keep_bytes``. Only files the logger names itself (``omr-*.mcap`` and
their rotations) are candidates, and never the file being written, whatever
the limits say. Zero turns a limit off. What was removed is the logger's
event ``log-retention`` in the new file.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import NamedTuple

PATTERN = "omr-*.mcap"
DAY_S = 86400.0


class LogFile(NamedTuple):
    path: Path
    size: int  # bytes
    mtime: float  # s since the epoch


def candidates(folder: str | Path, keep: Path) -> list[LogFile]:
    """The folder's log files other than ``keep`` (the file being written), oldest first."""
    files = []
    for path in Path(folder).glob(PATTERN):
        try:
            if path.samefile(keep):
                continue
        except OSError:  # keep does not exist yet: compare names
            if path.resolve() == Path(keep).resolve():
                continue
        try:
            st = path.stat()
        except OSError:  # removed meanwhile
            continue
        files.append(LogFile(path, st.st_size, st.st_mtime))
    return sorted(files, key=lambda f: (f.mtime, f.path.name))


def to_remove(files: list[LogFile], current_bytes: int, keep_bytes: int, keep_days: float,
              now: float) -> list[LogFile]:
    """Which of ``files`` (oldest first) go: older than ``keep_days``, then the oldest until the
    rest and the current file's ``current_bytes`` fit in ``keep_bytes``. Pure: no file is touched."""
    keep = list(files)
    gone = []
    if keep_days > 0:
        cutoff = now - keep_days * DAY_S
        gone = [f for f in keep if f.mtime < cutoff]
        keep = [f for f in keep if f.mtime >= cutoff]
    if keep_bytes > 0:
        total = current_bytes + sum(f.size for f in keep)
        while keep and total > keep_bytes:
            total -= keep[0].size
            gone.append(keep.pop(0))
    return gone


def apply(folder: str | Path, current: Path, keep_bytes: int, keep_days: float, current_bytes: int = 0,
          now: float | None = None) -> tuple[list[LogFile], list[str]]:
    """Remove what :func:`to_remove` chooses; (removed files, errors as text)."""
    if keep_bytes <= 0 and keep_days <= 0:
        return [], []
    chosen = to_remove(candidates(folder, current), current_bytes, keep_bytes, keep_days,
                       time.time() if now is None else now)
    removed, errors = [], []
    for f in chosen:
        try:
            os.unlink(f.path)
            removed.append(f)
        except FileNotFoundError:
            continue
        except OSError as exc:
            errors.append(f"{f.path.name}: {exc.strerror}")
    return removed, errors


def describe(removed: list[LogFile], errors: list[str], keep_bytes: int, keep_days: float,
             now: float) -> str:
    """The event's detail: what was removed and why."""
    limits = ", ".join(x for x in (f"keep_bytes {keep_bytes}" if keep_bytes > 0 else "",
                                   f"keep_days {keep_days:g}" if keep_days > 0 else "") if x)
    parts = [f"{f.path.name} ({f.size} B, {(now - f.mtime) / DAY_S:.1f} days old)" for f in removed]
    text = f"removed {len(removed)} file{'s' if len(removed) != 1 else ''} " \
           f"({sum(f.size for f in removed)} B) by {limits}: " + ", ".join(parts)
    return text + (f"; could not remove {', '.join(errors)}" if errors else "")
