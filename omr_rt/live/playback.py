"""``omr-rt replay FILE.mcap --live``: a log served through the live server, at its recorded spacing.

The same channels as a live run (:class:`~omr_rt.live.channels.LiveChannels`,
not decimated: every message of the log goes out, in the log's order, at its
log time), so a recorded run and a live one look the same in Foxglove. The
SDK's playback control (``Capability.PlaybackControl`` with the log's time
range, and ``Capability.Time``) gives Foxglove's timeline its play, pause,
seek and speed: :class:`Player` follows them. Playback starts paused and
plays once a client subscribes to a channel; at the end it says Ended and
waits (a seek plays it again) until SIGINT or SIGTERM.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import foxglove
from foxglove.websocket import (Capability, PlaybackCommand, PlaybackState, PlaybackStatus, ServerListener)
from mcap.reader import make_reader

from ..errors import LogError
from ..logs.reader import McapLog
from .channels import LiveChannels
from .server import start_server

MIN_SPEED, MAX_SPEED = 0.01, 100.0
TIME_PERIOD_S = 1.0 / 30  # the server's time to the clients (the timeline's cursor)


def time_range(path: Path) -> tuple[int, int]:
    """(first, last) log time [ns]: from the summary of a finished file, else by reading it through."""
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
        if summary is not None and summary.statistics is not None and summary.statistics.message_count:
            return summary.statistics.message_start_time, summary.statistics.message_end_time
    except Exception:  # a file cut short has no summary: read it through
        pass
    log = McapLog(path)
    times = [t for _, t, _ in log.messages()]
    if not times:
        raise LogError(f"{path}: no messages to play ({log.status()})")
    return min(times), max(times)


def run_bounds(path: Path) -> tuple[tuple, tuple]:
    """The run's bounds from its ``omr_rt.run`` metadata (written before the first message)."""
    log = McapLog(path)
    messages = log.messages()
    next(messages, None)
    messages.close()
    info = log.run_info
    return info.lower_bounds, info.upper_bounds


def clamp_speed(speed: float) -> float:
    return MAX_SPEED if speed != speed or speed > MAX_SPEED else max(MIN_SPEED, speed)


class Player:
    """The log's messages in order, each published once the playback clock reaches its log time.
    Log time runs at ``speed`` times the monotonic clock while playing."""

    def __init__(self, path: Path, channels: LiveChannels, speed: float):
        self.path, self.channels = path, channels
        self.start, self.end = time_range(path)
        self.speed = clamp_speed(speed)
        self.status = PlaybackStatus.Paused
        self.published = 0
        self._open(self.start)

    def _open(self, from_ns: int) -> None:
        self.messages = McapLog(self.path).messages()
        self.pending = None
        self.skip_before = from_ns
        self.anchor_log, self.anchor_wall = from_ns, time.monotonic()
        self.channels.views.restart()

    def now(self) -> int:
        """The playback clock [ns of log time]."""
        if self.status != PlaybackStatus.Playing:
            return self.anchor_log
        return self.anchor_log + int((time.monotonic() - self.anchor_wall) * 1e9 * self.speed)

    def _rebase(self) -> None:
        self.anchor_log, self.anchor_wall = min(self.now(), self.end), time.monotonic()

    def play(self) -> None:
        if self.status == PlaybackStatus.Paused:
            self.anchor_wall = time.monotonic()
            self.status = PlaybackStatus.Playing

    def pause(self) -> None:
        if self.status == PlaybackStatus.Playing:
            self._rebase()
            self.status = PlaybackStatus.Paused

    def set_speed(self, speed: float) -> None:
        self._rebase()
        self.speed = clamp_speed(speed)

    def seek(self, log_time_ns: int) -> None:
        target = max(self.start, min(log_time_ns, self.end))
        self._open(target)
        if self.status == PlaybackStatus.Ended:
            self.status = PlaybackStatus.Paused

    def step(self) -> float | None:
        """Publish what is due; the seconds to wait for the next message, None if playing on is not
        possible now (paused, or the end)."""
        if self.status != PlaybackStatus.Playing:
            return None
        now, publish = self.now(), self.channels.publish
        while True:
            if self.pending is None:
                self.pending = next(self.messages, None)
                if self.pending is None:
                    self.status, self.anchor_log = PlaybackStatus.Ended, self.end
                    return None
            topic, log_time, message = self.pending
            if log_time < self.skip_before:
                self.pending = None
                continue
            if log_time > now:
                return (log_time - now) / 1e9 / self.speed
            publish(topic, log_time, message)  # a CDR log's messages too, as the live view's JSON
            self.published += 1
            self.pending = None

    def state(self, request_id: str | None = None, did_seek: bool = False) -> PlaybackState:
        return PlaybackState(status=self.status, current_time=min(self.now(), self.end), playback_speed=self.speed,
                             did_seek=did_seek, request_id=request_id)


class PlaybackListener(ServerListener):
    """The timeline's requests, and the first subscription that starts playback."""

    def __init__(self, player: Player, lock: threading.Lock):
        self.player, self.lock = player, lock
        self.subscribed = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.subscribed.set()

    def on_playback_control_request(self, request) -> PlaybackState:
        with self.lock:
            player = self.player
            if request.seek_time is not None:
                player.seek(request.seek_time)
            player.set_speed(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                player.play()
            elif request.playback_command == PlaybackCommand.Pause:
                player.pause()
            return player.state(request.request_id, did_seek=request.seek_time is not None)


def serve_log(path: str | Path, live, speed: float, announce=print) -> dict:
    """Serve ``path`` on ``live``'s address until SIGINT or SIGTERM; what was played."""
    path = Path(path)
    lower, upper = run_bounds(path)
    channels = LiveChannels(live.rate_hz, live.path_length, decimate=False, lower=lower, upper=upper)
    player = Player(path, channels, speed)
    lock = threading.Lock()
    listener = PlaybackListener(player, lock)
    stopping = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stopping.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    foxglove.set_log_level("CRITICAL")
    try:
        server = start_server(live, listener, [], f"omr-rt replay {path.name}",
                              [Capability.PlaybackControl, Capability.Time], (player.start, player.end))
    except Exception as exc:
        for s, handler in previous.items():
            signal.signal(s, handler)
        raise LogError(f"replay --live: cannot serve on {live.host}:{live.port}: {exc}") from None
    announce(f"serving {path} on ws://{live.host}:{server.port} (open it in Foxglove: "
             f"{server.app_url() or 'ws://' + live.host}); playback starts when a client subscribes; Ctrl-C ends")
    last_status, next_time = player.status, 0.0
    try:
        while not stopping.is_set():
            if not listener.subscribed.is_set():
                listener.subscribed.wait(0.05)
                if listener.subscribed.is_set():
                    with lock:
                        player.play()
                        server.broadcast_playback_state(player.state())
                continue
            with lock:
                wait = player.step()
                status = player.status
                if status != last_status:
                    server.broadcast_playback_state(player.state())
                now = time.monotonic()
                if status == PlaybackStatus.Playing and now >= next_time:
                    next_time = now + TIME_PERIOD_S
                    server.broadcast_time(player.now())
            last_status = status
            time.sleep(min(wait, 0.05) if wait is not None else 0.02)
    finally:
        server.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return {"file": str(path), "published": player.published, "status": player.status.name.lower(),
            "start_ns": player.start, "end_ns": player.end}
