"""MCAP logs: the channel layout shared by the simulator, the daemon and replay.

Every channel uses message encoding ``json`` with a ``jsonschema`` schema:
Foxglove and ``mcap cat --json`` decode them with no code of this project, and
a person can read them. Times: ``log_time`` is integer nanoseconds (simulated
time for offline runs, CLOCK_REALTIME for the daemon); inside messages, ``t``
is seconds since the start of the run.

Channels
  /omr/state    per control step: t, q, qdot, q_d, qdot_d, tau, tau_ct, tau_lv, f, a
  /can/rx       every frame received, fields as ROS 2 can_msgs/Frame plus the bus timestamp
  /can/tx       every frame sent
  /omr/timing   per tick: tick, wake_latency_us, compute_us, missed
  /omr/events   lifecycle and faults: level, event, detail
Metadata ``omr_rt.config`` holds the effective config (TOML source and path).

Chunks are zstd-compressed and closed at least every ``chunk_interval_s`` of
log time (:meth:`LogWriter.maybe_flush`), so a crash loses at most that much.
"""

from __future__ import annotations

import json
from pathlib import Path

import orjson
from mcap.writer import CompressionType, Writer

from .errors import LogError

PROFILE = ""  # plain MCAP: no ROS profile
_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}

STATE_SCHEMA = {
    "title": "omr_rt.State",
    "description": "One control step. SI units: m, rad, m/s, rad/s, N m (wheel torques).",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "time since start [s]"},
        **{name: _VEC3 for name in ("q", "qdot", "q_d", "qdot_d", "tau", "tau_ct", "tau_lv", "f", "a")},
    },
}
FRAME_SCHEMA = {
    "title": "omr_rt.CanFrame",
    "description": "A classical CAN frame, field names as ROS 2 can_msgs/msg/Frame.",
    "type": "object",
    "properties": {
        "timestamp": {"type": "number", "description": "bus timestamp [s] (kernel or localcan)"},
        "id": {"type": "integer"},
        "is_rtr": {"type": "boolean"},
        "is_extended": {"type": "boolean"},
        "is_error": {"type": "boolean"},
        "dlc": {"type": "integer"},
        "data": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 255}},
    },
}
TIMING_SCHEMA = {
    "title": "omr_rt.Timing",
    "type": "object",
    "properties": {
        "tick": {"type": "integer"},
        "wake_latency_us": {"type": "number", "description": "wake-up lateness after the deadline"},
        "compute_us": {"type": "number", "description": "read + update + write"},
        "missed": {"type": "integer", "description": "ticks skipped before this one"},
    },
}
EVENT_SCHEMA = {
    "title": "omr_rt.Event",
    "type": "object",
    "properties": {
        "t": {"type": "number"},
        "level": {"type": "string", "enum": ["info", "warning", "fault"]},
        "event": {"type": "string"},
        "detail": {"type": "string"},
    },
}
CHANNELS = {
    "/omr/state": STATE_SCHEMA,
    "/can/rx": FRAME_SCHEMA,
    "/can/tx": FRAME_SCHEMA,
    "/omr/timing": TIMING_SCHEMA,
    "/omr/events": EVENT_SCHEMA,
}
_dumps = orjson.dumps  # compact, valid JSON (NaN becomes null), several times faster than json


def frame_message(timestamp: float, arbitration_id: int, data: bytes, is_rtr=False,
                  is_extended=False, is_error=False, dlc=None) -> dict:
    return {
        "timestamp": timestamp,
        "id": arbitration_id,
        "is_rtr": is_rtr,
        "is_extended": is_extended,
        "is_error": is_error,
        "dlc": len(data) if dlc is None else dlc,
        "data": list(data),
    }


class LogWriter:
    """start -> add -> finish, after the mcap library's own lifecycle.

    Not for the real-time path: JSON encoding costs microseconds per message;
    the daemon runs this in its logger process.
    """

    def __init__(self, path: str | Path, chunk_interval_s: float = 1.0, chunk_size: int = 4 * 1024 * 1024):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = open(self.path, "wb")
        except OSError as exc:
            raise LogError(f"cannot write log {self.path}: {exc.strerror}") from exc
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="omr-rt")
        self._channels: dict[str, int] = {}
        for topic, schema in CHANNELS.items():
            schema_id = self._writer.register_schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        self._sequence = dict.fromkeys(self._channels, 0)
        self._chunk_interval_ns = int(chunk_interval_s * 1e9)
        self._last_flush_ns: int | None = None
        self.messages = 0
        self.finished = False

    def add(self, topic: str, log_time_ns: int, message: dict) -> None:
        self.add_encoded(topic, log_time_ns, _dumps(message))

    def add_encoded(self, topic: str, log_time_ns: int, data: bytes) -> None:
        channel = self._channels[topic]
        seq = self._sequence[topic]
        self._sequence[topic] = seq + 1
        self._writer.add_message(channel, log_time_ns, data, log_time_ns, seq)
        self.messages += 1
        self.maybe_flush(log_time_ns)

    def maybe_flush(self, log_time_ns: int) -> None:
        """Close the chunk in progress when chunk_interval_s of log time has passed."""
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif log_time_ns - self._last_flush_ns >= self._chunk_interval_ns:
            self._writer.flush()
            self._last_flush_ns = log_time_ns

    def add_config(self, source: str, text: str) -> None:
        self._writer.add_metadata("omr_rt.config", {"source": source, "toml": text})

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def bytes_written(self) -> int:
        return self._stream.tell()

    def finish(self) -> None:
        """Write the summary and index and close the file."""
        if self.finished:
            return
        self.finished = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()


def state_message(t: float, q, qdot, q_d, qdot_d, tau, tau_ct, tau_lv, f, a) -> dict:
    return {
        "t": t, "q": list(q), "qdot": list(qdot), "q_d": list(q_d), "qdot_d": list(qdot_d),
        "tau": list(tau), "tau_ct": list(tau_ct), "tau_lv": list(tau_lv), "f": list(f), "a": list(a),
    }


def write_record(writer: LogWriter, rec, start_ns: int = 0) -> None:
    """Write a :class:`~omr_rt.record.RunRecord` to the state channel."""
    arrays = [rec.q, rec.qdot, rec.q_d, rec.qdot_d, rec.tau, rec.tau_ct, rec.tau_lv, rec.f, rec.a]
    lists = [a.tolist() for a in arrays]
    for k, t in enumerate(rec.t.tolist()):
        writer.add("/omr/state", start_ns + int(round(t * 1e9)), state_message(t, *(x[k] for x in lists)))
