"""Writing an MCAP log with the channels of :mod:`omr_rt.logs.layout`, in either encoding.

``encoding="cdr"`` (the daemon's default): ROS 2 CDR with ``ros2msg`` schemas
(:mod:`omr_rt.logs.cdr`); a tick's frames are one message per direction.
``encoding="json"``: JSON with ``jsonschema`` schemas, one message per frame,
for people who read logs with ``mcap cat``. A channel without a CDR codec is
JSON in either file.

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
from . import cdr
from .layout import CHANNELS, CONFIG_METADATA, FRAME_COUNTS_METADATA, FRAME_TOPICS, STATE_TOPIC, frame_messages, \
    state_message

PROFILE = ""  # plain MCAP: no ROS profile (the CDR channels need none to be decoded)
ENCODINGS = ("cdr", "json")
_dumps = orjson.dumps  # compact, valid JSON (NaN becomes null), several times faster than json


class LogWriter:
    """start -> add -> finish, after the mcap library's own lifecycle.

    Not for the real-time path: encoding costs microseconds per message; the
    daemon runs this in its logger process.
    """

    def __init__(self, path: str | Path, chunk_interval_s: float = 1.0, chunk_size: int = 4 * 1024 * 1024,
                 encoding: str = "json"):
        if encoding not in ENCODINGS:
            raise LogError(f"unknown log encoding {encoding!r} (known: {', '.join(ENCODINGS)})")
        self.path = Path(path)
        self.encoding = encoding
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = open(self.path, "wb")
        except OSError as exc:
            raise LogError(f"cannot write log {self.path}: {exc.strerror}") from exc
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="omr-rt")
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, object] = {}
        for topic, schema in CHANNELS.items():
            codec = cdr.CODECS.get(topic) if encoding == "cdr" else None
            if codec is None:
                schema_id = self._writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
                self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
                self._encoders[topic] = _dumps
            else:
                schema_id = self._writer.register_schema(codec.name, cdr.SCHEMA_ENCODING, codec.definition.encode())
                self._channels[topic] = self._writer.register_channel(topic, cdr.MESSAGE_ENCODING, schema_id)
                self._encoders[topic] = codec.encode
        self._batched = {t for t in FRAME_TOPICS if encoding == "cdr" and t in cdr.CODECS}
        self._sequence = dict.fromkeys(self._channels, 0)
        self._chunk_interval_ns = int(chunk_interval_s * 1e9)
        self._last_flush_ns: int | None = None
        self.messages = 0
        self.frames = dict.fromkeys(FRAME_TOPICS, 0)
        self.finished = False
        self._stream.flush()  # the file is an MCAP file from now on, also if the writer is killed at once

    def add(self, topic: str, log_time_ns: int, message: dict) -> None:
        """One message, a dict with the fields of the channel's JSON schema (a frame, on a frame topic)."""
        if topic in self._batched and "frames" not in message:  # one frame: a CDR file's batch of one
            message = {"frames": [message]}
        self.add_encoded(topic, log_time_ns, self._encoders[topic](message))

    def add_frames(self, topic: str, frames: list, common_stamp: float | None = None) -> None:
        """A tick's frame records of one direction: received ones (timestamp, id, flags, dlc, data),
        or sent ones (id, flags, dlc, data) sent at ``common_stamp`` [s]. One message in a CDR
        file (its first frame's time), one per frame in a JSON file."""
        if not frames:
            return
        self.frames[topic] += len(frames)
        if topic in self._batched:
            stamp = frames[0][0] if common_stamp is None else common_stamp
            self.add_encoded(topic, int(stamp * 1e9), cdr.encode_frame_records(frames, common_stamp))
            return
        for log_time_ns, message in frame_messages(frames, common_stamp):
            self.add(topic, log_time_ns, message)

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
        """Write the frame counts, the summary and index, and close the file."""
        if self.finished:
            return
        self.finished = True
        try:
            self._writer.add_metadata(FRAME_COUNTS_METADATA, {t: str(n) for t, n in self.frames.items()})
            self._writer.finish()
        finally:
            self._stream.close()


def write_run_record(writer: LogWriter, rec: RunRecord, start_ns: int = 0) -> None:
    """Write a :class:`~omr_rt.metrics.record.RunRecord` to the state channel."""
    arrays = [rec.q, rec.qdot, rec.q_d, rec.qdot_d, rec.qddot_d, rec.tau, rec.tau_ct, rec.tau_lv, rec.f, rec.a]
    lists = [a.tolist() for a in arrays]
    for k, t in enumerate(rec.t.tolist()):
        writer.add(STATE_TOPIC, start_ns + int(round(t * 1e9)), state_message(t, *(x[k] for x in lists)))
