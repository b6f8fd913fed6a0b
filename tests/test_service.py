"""The daemon's housekeeping on a fake timeline: systemd watchdog pings counted exactly.

The daemon runs in-process on python-can's virtual bus with logging off; its loop is replaced by
one that calls the housekeeping the daemon hands it at the times of a fake timeline, as the real
loop would after each tick, and then reports a stop.
"""

import socket
import uuid

import pytest

from omr_rt import config as config_mod
from omr_rt.daemon import service
from omr_rt.daemon.sdnotify import Notifier
from omr_rt.daemon.service import Daemon, RunOptions


class Timeline:
    """Stands in for the loop: housekeeping at ``ticks`` times ``tick_s`` apart, reading the notify
    socket as it goes (a datagram queue holds only a few), then a stop."""

    def __init__(self, notify_socket, ticks, tick_s):
        self.notify_socket, self.ticks, self.tick_s = notify_socket, ticks, tick_s
        self.messages = []
        self.runs = 0

    def loop(self, read, housekeeping, *rest, **options):
        """The loop's constructor: only the housekeeping matters here (the rest, the read and how
        stops are asked for, is the real loop's business)."""
        timeline = self

        class FakeLoop:
            def run(self, phase, clock, *stop):
                timeline.runs += 1
                for k in range(timeline.ticks):
                    housekeeping(5000.0 + k * timeline.tick_s)
                    timeline.collect()
                return False

        return FakeLoop()

    def collect(self):
        while True:
            try:
                self.messages.append(self.notify_socket.recv(4096).decode())
            except BlockingIOError:
                return


@pytest.mark.parametrize("watchdog_usec, ticks, tick_s, pings", [
    (200_000, 3334, 0.003, 99),  # WatchdogSec 0.2 s: a ping every 0.1 s = every 34 ticks of 3 ms
    (1_000_000, 14_286, 0.0007, 20),  # WatchdogSec 1 s: every 0.5 s = 715 ticks of 0.7 ms: 0, ..., 13585
    (0, 3334, 0.003, 0),  # no WatchdogSec: no ping
])
def test_watchdog_pings_at_half_of_watchdog_sec(tmp_path, monkeypatch, watchdog_usec, ticks, tick_s, pings):
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify"))
    notify.setblocking(False)
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": str(watchdog_usec)})
    assert notifier.watchdog_interval_s == watchdog_usec / 2e6
    timeline = Timeline(notify, ticks, tick_s)
    monkeypatch.setattr(service, "Loop", timeline.loop)
    # logging off: no logger process; the Linux default timer slack: the test process keeps its own
    config = config_mod.from_dict({"logging": {"enabled": False}, "daemon": {"timer_slack_ns": 50_000}})
    daemon = Daemon(config, RunOptions(interface="virtual", channel="watchdog-" + uuid.uuid4().hex[:8]),
                    notifier=notifier)
    summary = daemon.run()
    timeline.collect()
    notify.close()
    assert timeline.runs == 1 and summary["exit_code"] == 0
    assert timeline.messages.count("WATCHDOG=1") == pings
    assert notifier.failures == 0  # every ping was sent, none lost on a full queue
    assert [m for m in timeline.messages if m != "WATCHDOG=1"][-1].startswith("STOPPING=1")
