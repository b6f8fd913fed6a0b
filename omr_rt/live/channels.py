"""The live server's channels: the log's own (same topics, JSON, same JSON schemas) and the views.

:class:`LiveChannels` takes a message as the log's reader gives it (a dict) and
publishes it as JSON where a client subscribed. State and
timing can be decimated to ``rate_hz`` (the live daemon does; a playback
does not). :class:`LiveSink` is what :func:`omr_rt.logs.logger.write_records`
writes to, as it writes to the MCAP writer: so the live channels carry the
log's messages, made by the log's own code, from the loop's records.
"""

from __future__ import annotations

import json

import orjson
from foxglove import Channel, Schema

from ..logs import layout
from ..logs.layout import EVENTS_TOPIC, STATE_TOPIC, TIMING_TOPIC
from .views import Views

DECIMATED = (STATE_TOPIC, TIMING_TOPIC)
# the live server's own counters, once a second
STATS_TOPIC = "/omr/live"
STATS_SCHEMA = {
    "title": "omr_rt.Live",
    "description": "The live server's counters since it started.",
    "type": "object",
    "properties": {name: {"type": "integer"} for name in (
        "batches", "clients", "client_messages", "forwarded", "refused", "rate_limited", "refused_channels")},
}


def log_channel(topic: str, schema: dict) -> Channel:
    """A channel as the MCAP log registers it: JSON messages, its JSON schema by title."""
    return Channel(topic, message_encoding="json",
                   schema=Schema(name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()))


class LiveChannels:
    def __init__(self, rate_hz: float, path_length: int, decimate: bool = True, lower=(0.0,) * 3, upper=(0.0,) * 3):
        self.channels = {topic: log_channel(topic, schema) for topic, schema in layout.CHANNELS.items()}
        self.views = Views(rate_hz, path_length, lower, upper)
        self.period_ns = int(1e9 / rate_hz) if decimate else 0
        self.last_ns = dict.fromkeys(DECIMATED, -(1 << 62))

    def wanted(self, topic: str) -> bool:
        """Whether a message on ``topic`` would reach anyone (a client of it, or of a view made from it)."""
        if topic == STATE_TOPIC or topic == EVENTS_TOPIC:
            return True  # the views are made from them
        channel = self.channels.get(topic)
        return channel is not None and channel.has_sinks()

    def due(self, topic: str, log_time_ns: int) -> bool:
        """Decimation: whether a state or timing message at ``log_time_ns`` goes out (and is counted so)."""
        if topic not in self.last_ns:
            return True
        if log_time_ns - self.last_ns[topic] < self.period_ns:
            return False
        self.last_ns[topic] = log_time_ns
        return True

    def publish(self, topic: str, log_time_ns: int, message: dict) -> None:
        """One of the log's messages, as the log's reader gives it: JSON to the channel's clients."""
        channel = self.channels.get(topic)
        if channel is None:
            return
        if channel.has_sinks():
            channel.log(orjson.dumps(message), log_time=log_time_ns)
        if topic == STATE_TOPIC:
            if self.views.due(log_time_ns):
                self.views.state(log_time_ns, message)
        elif topic == EVENTS_TOPIC:
            self.views.event(log_time_ns, message)


class LiveSink:
    """The writer :func:`~omr_rt.logs.logger.write_records` writes to: messages to the live channels."""

    def __init__(self, channels: LiveChannels):
        self.channels = channels

    def add(self, topic: str, log_time_ns: int, message: dict) -> None:
        self.channels.publish(topic, log_time_ns, message)

    def add_frames(self, topic: str, frames: list, common_stamp: float | None = None) -> None:
        """A tick's frame records, one JSON message per frame as in a JSON log."""
        for log_time_ns, message in layout.frame_messages(frames, common_stamp):
            self.channels.publish(topic, log_time_ns, message)

    def add_metadata(self, name: str, data: dict) -> None:
        pass  # the run's metadata is the log's; the live view shows messages
