"""The daemon's use of the boards' telemetry: ask for it, log it, act on the [safety] limits.

:meth:`BoardWatch.housekeeping` runs after every tick of every phase, never in
the tick's timed part (the loop's ``housekeeping``): it sends the poller's RTR
requests (``[boards] telemetry = "poll"``) to the boards that have sent a heartbeat, checks the limits when new
telemetry came, and hands the log one ``/omr/boards`` record per board at
``telemetry_rate_hz``. A warning level crossed is a warning event and a
systemd STATUS line; a stop level crossed, while the axes are armed, asks the
daemon for its controlled stop (``stop(reason)``), so that the robot comes to
rest before the board reaches its own limit and disarms. Real-time safe in
the sense of the loop's housekeeping: a few sends and records per call.
"""

from __future__ import annotations

import time

from ..logs.layout import board_record
from ..realtime.clocks import Every
from .limits import BoardLimits
from .poller import TelemetryPoller


class BoardWatch:
    def __init__(self, hw, config, event, status, stop, armed, log=None, t0_wall: float = 0.0):
        b = config.boards
        self.hw, self.event, self.status, self.stop, self.armed = hw, event, status, stop, armed
        self.log, self.t0_wall = log, t0_wall
        self.poller = TelemetryPoller(hw.node_ids, b.telemetry_rate_hz if b.telemetry == "poll" else 0.0)
        self.limits = BoardLimits(config.safety)
        self._logging = Every(1.0 / b.telemetry_rate_hz if b.telemetry_rate_hz else 0.0)
        self._received = -1
        self.stops: list[str] = []  # stop reasons asked for

    def housekeeping(self, now: float) -> None:
        hw = self.hw
        for node, cmd in self.poller.due(now):
            if hw.axes[node].heartbeat_count:  # a board not heard from yet (STARTING) is not asked
                hw.request(node, cmd)
        received = sum(board.received for board in hw.reports)
        if received == self._received:
            return
        self._received = received
        for level, text in self.limits.check(hw.reports):
            if level == "stop":
                self.event("warning", "board-stop", text)
                if self.armed():  # once: a second stop request would make the stop immediate
                    self.status(f"STOPPING: {text}")
                    if not self.stops:
                        self.stop(text)
                    self.stops.append(text)
            else:
                self.event("warning", "board-warning", text)
                self.status(f"WARNING: {text}")
        if self.log is not None and self._logging.due(now):
            wall = time.time_ns()
            t = wall / 1e9 - self.t0_wall
            for board in hw.reports:
                if board.received:
                    self.log.add(board_record(wall, t, board.node_id, tuple(board.values().values())))
