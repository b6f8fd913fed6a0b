"""Writing an MCAP log with the channels of :mod:`omr_rt.logs.layout`.

Chunks are zstd-compressed and closed at least every ``chunk_interval_s`` of
log time (:meth:`LogWriter.maybe_flush`), so a crash loses at most that much.
"""

from __future__ import annotations

import json
from pathlib import Path

import orjson
from mcap.writer import CompressionType, Writer

from ..errors import LogError
from ..metrics.record import RunRecord
from .layout import CHANNELS, CONFIG_METADATA, STATE_TOPIC, state_message

PROFILE = ""  # plain MCAP: no ROS profile
_dumps = orjson.dumps  # compact, valid JSON (NaN becomes null), several times faster than json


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
        self._stream.flush()  # a file killed before its first chunk still opens as MCAP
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
            self._stream.flush()  # the whole chunk on disk, not its tail in Python's buffer
            self._last_flush_ns = log_time_ns

    def add_config(self, source: str, text: str) -> None:
        self._writer.add_metadata(CONFIG_METADATA, {"source": source, "toml": text})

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


def write_run_record(writer: LogWriter, rec: RunRecord, start_ns: int = 0) -> None:
    """Write a :class:`~omr_rt.metrics.record.RunRecord` to the state channel."""
    arrays = [rec.q, rec.qdot, rec.q_d, rec.qdot_d, rec.qddot_d, rec.tau, rec.tau_ct, rec.tau_lv, rec.f, rec.a]
    lists = [a.tolist() for a in arrays]
    for k, t in enumerate(rec.t.tolist()):
        writer.add(STATE_TOPIC, start_ns + int(round(t * 1e9)), state_message(t, *(x[k] for x in lists)))
