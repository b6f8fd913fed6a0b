"""[logging] keep_bytes and keep_days: the oldest finished files go, never the one being written."""

import os
import time

from omr_rt.logs import retention
from omr_rt.logs.layout import event_record, state_record
from omr_rt.logs.logger import LogClient
from omr_rt.logs.reader import McapLog

DAY = 86400.0
NOW = 1.8e9


def files(*spec):
    """LogFile records (name, size, age in days), oldest first as candidates() gives them."""
    from pathlib import Path
    return sorted((retention.LogFile(Path(n), size, NOW - age * DAY) for n, size, age in spec),
                  key=lambda f: f.mtime)


def names(chosen):
    return [f.path.name for f in chosen]


def test_keep_days_removes_what_is_older():
    old = files(("omr-a.mcap", 10, 9.0), ("omr-b.mcap", 10, 3.1), ("omr-c.mcap", 10, 2.9), ("omr-d.mcap", 10, 0.1))
    assert names(retention.to_remove(old, 0, 0, 3.0, NOW)) == ["omr-a.mcap", "omr-b.mcap"]


def test_keep_bytes_removes_the_oldest_until_the_rest_fits():
    old = files(("omr-a.mcap", 400, 4), ("omr-b.mcap", 300, 3), ("omr-c.mcap", 200, 2), ("omr-d.mcap", 100, 1))
    # with the current file's 150 B: 1150 -> remove a (750) -> remove b (450) <= 500
    assert names(retention.to_remove(old, 150, 500, 0, NOW)) == ["omr-a.mcap", "omr-b.mcap"]
    assert names(retention.to_remove(old, 0, 1000, 0, NOW)) == []  # fits already
    assert names(retention.to_remove(old, 10_000, 500, 0, NOW)) == names(old)  # the current alone is too big


def test_both_limits_and_neither():
    old = files(("omr-a.mcap", 100, 10), ("omr-b.mcap", 100, 5), ("omr-c.mcap", 100, 1))
    assert names(retention.to_remove(old, 0, 150, 7, NOW)) == ["omr-a.mcap", "omr-b.mcap"]
    assert retention.to_remove(old, 10 ** 9, 0, 0, NOW) == []


def test_only_our_files_are_candidates_and_never_the_current(tmp_path):
    for name, age in (("omr-20250101-000000.mcap", 3), ("omr-20250102-000000-001.mcap", 2), ("notes.mcap", 5),
                      ("omr-x.txt", 5), ("omr-20250103-000000.mcap", 1)):
        path = tmp_path / name
        path.write_bytes(b"x" * 10)
        os.utime(path, (NOW - age * DAY, NOW - age * DAY))
    current = tmp_path / "omr-20250103-000000.mcap"
    assert names(retention.candidates(tmp_path, current)) == ["omr-20250101-000000.mcap",
                                                              "omr-20250102-000000-001.mcap"]


def feed(client, ticks, start_ns):
    for k in range(ticks):
        client.add(state_record(start_ns + k * 1_000_000, k * 1e-3, *([(0.1 * k, 0.2, 0.3)] * 10)))
        client.flush()


def test_the_logger_removes_old_files_when_it_opens_one_and_says_so(tmp_path):
    sizes = {}
    for age in (5, 4, 3, 2, 1):  # five finished logs of earlier runs, 1000 B each
        path = tmp_path / f"omr-2025010{6 - age}-000000.mcap"
        path.write_bytes(b"\x89MCAP0\r\n" + bytes(992))
        os.utime(path, (time.time() - age * DAY, time.time() - age * DAY))
        sizes[path.name] = 1000
    (tmp_path / "keep-me.mcap").write_bytes(bytes(5000))  # not a name the logger gives
    client = LogClient(tmp_path, None, "<test>", "", keep_bytes=2500, keep_days=3.5)
    feed(client, 10, time.time_ns())
    client.add(event_record(time.time_ns(), 0.5, "info", "later", ""))
    assert client.close() == 0
    left = sorted(p.name for p in tmp_path.iterdir())
    new = client.first_path.name
    # 5 and 4 days: older than 3.5; then 3 days: 3000 B of old files do not fit in 2500
    assert left == sorted(["omr-20250104-000000.mcap", "omr-20250105-000000.mcap", "keep-me.mcap", new])
    events = [m for _, _, m in McapLog(client.first_path).messages(topics=["/omr/events"])]
    assert [e["event"] for e in events] == ["log-retention", "later"]
    assert events[0]["level"] == "info"
    detail = events[0]["detail"]
    assert detail.startswith("removed 3 files (3000 B) by keep_bytes 2500, keep_days 3.5: ")
    for name in ("omr-20250101-000000.mcap", "omr-20250102-000000.mcap", "omr-20250103-000000.mcap"):
        assert name in detail


def test_rotation_with_a_tiny_keep_bytes_removes_every_finished_file_but_never_the_open_one(tmp_path):
    client = LogClient(tmp_path, None, "<test>", "", chunk_interval_s=0.01, rotate_bytes=20_000, keep_bytes=1)
    start = time.time_ns()
    for k in range(8):  # each round closes a chunk past 20 kB: the logger rotates
        feed(client, 300, start + k * 300_000_000)
        client.drain(5.0)
        time.sleep(0.2)
    assert client.close() == 0
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 1 and left[0].startswith(client.first_path.stem + "-0")  # the last rotation, finished
    last = McapLog(tmp_path / left[0])
    events = [m for _, _, m in last.messages(topics=["/omr/events"])]
    assert last.finished and [e["event"] for e in events] == ["log-retention"]
    assert "removed 1 file " in events[0]["detail"] and "by keep_bytes 1: " in events[0]["detail"]
