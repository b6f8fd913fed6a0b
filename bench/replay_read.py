"""``python -m bench.replay_read ours|mcap FILE``: read a log once; print messages, seconds, peak KiB.

Peak memory is VmHWM, the process's own high-water mark (ru_maxrss after exec keeps the parent's)."""

from __future__ import annotations

import json
import sys
import time


def peak_kib() -> int:
    with open("/proc/self/status") as fh:
        return int(next(line for line in fh if line.startswith("VmHWM")).split()[1])


def main(reader: str, path: str) -> int:
    start = time.perf_counter()
    if reader == "ours":
        from omr_rt.analysis.replay import report

        count = report(path)["recovered_messages"]
    else:
        from mcap.reader import make_reader

        count = 0
        with open(path, "rb") as fh:
            for _, _, message in make_reader(fh).iter_messages():
                json.loads(message.data)
                count += 1
    print(count, time.perf_counter() - start, peak_kib())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
