"""Reading omr-rt MCAP logs, whole or cut short by a crash, in constant memory.

Records are read in file order with the mcap library's StreamReader, so no
summary or index is needed: a file whose writer died is read up to its last
complete chunk, and :class:`McapLog` says how many messages it recovered and
whether the file was finished (its footer present). The records inside a chunk
are parsed here with ``struct`` on the decompressed bytes (the library's
per-record objects cost more than the rest of a replay together).

Both encodings read as the same dicts (the fields of the JSON schemas in
:mod:`omr_rt.logs.layout`): JSON with orjson, CDR with the codecs of
:mod:`omr_rt.logs.cdr`. A CDR message holding a tick's frames is handed out a
frame at a time, each with its own bus time as ``log_time``, exactly as a JSON
file has them; :attr:`McapLog.recovered` counts frames, not batches.
"""

from __future__ import annotations

import struct
from pathlib import Path

import orjson
import zstandard
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ..errors import LogError
from ..metrics.record import STATE_FIELDS, RecordBuilder, RunRecord
from . import cdr
from .layout import CONFIG_METADATA, STATE_TOPIC, RunInfo, parse_run_metadata

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x03, 0x04, 0x05
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U16, _U32 = struct.Struct("<H"), struct.Struct("<I")
_ZERO = (0.0, 0.0, 0.0)
_SINGLE, _BATCH, _UNKNOWN = 0, 1, 2


def _chunk_bytes(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    if chunk.compression == "":
        return chunk.data
    raise LogError(f"unknown chunk compression {chunk.compression!r}")


def _string(data, offset: int) -> tuple[str, int]:
    """A u32-prefixed UTF-8 string of an MCAP record, and the offset after it."""
    size = _U32.unpack_from(data, offset)[0]
    return bytes(data[offset + 4:offset + 4 + size]).decode(), offset + 4 + size


def _decoder(message_encoding: str, schema_name: str | None):
    """(kind, decode) for a channel's messages."""
    if message_encoding == "json":
        return _SINGLE, orjson.loads
    codec = cdr.DECODERS.get(schema_name) if message_encoding == cdr.MESSAGE_ENCODING else None
    if codec is None:
        return _UNKNOWN, None
    return (_BATCH if codec.batch else _SINGLE), codec.decode


class McapLog:
    """One pass over a log; iterate :meth:`messages`, then read the counters."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._stream = open(self.path, "rb")
        except OSError as exc:
            raise LogError(f"cannot read log {self.path}: {exc.strerror}") from exc
        if self._stream.read(len(MAGIC)) != MAGIC:
            self._stream.close()
            raise LogError(f"{self.path}: not an MCAP file")
        self._stream.seek(0)
        self.channels: dict[int, str] = {}  # id -> topic
        self.encodings: dict[str, str] = {}  # topic -> message encoding
        self._schemas: dict[int, str] = {}  # id -> name
        self._decoders: dict[int, tuple] = {}  # channel id -> (topic, kind, decode)
        self.metadata: dict[str, dict] = {}
        self.recovered = 0  # messages, a batch of frames counting as its frames
        self.message_records = 0  # MCAP message records read (a batch of frames is one)
        self.undecoded = 0  # messages of channels in an encoding this reader does not know
        self.finished = False
        self.error: str | None = None

    def messages(self, topics=None):
        """Yield (topic, log_time_ns, message dict) in file order, a frame at a time."""
        if self._stream.closed:  # else the closed file would read as an empty log
            raise LogError(f"{self.path}: read once already; open it again with McapLog() for another pass")
        wanted = set(topics) if topics else None
        try:
            for record in StreamReader(self._stream, emit_chunks=True, record_size_limit=1 << 30).records:
                if isinstance(record, Chunk):
                    yield from self._chunk_messages(record, wanted)
                elif isinstance(record, Message):
                    yield from self._decoded(record.channel_id, record.log_time, memoryview(record.data), wanted)
                elif isinstance(record, Schema):
                    self._schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    self._add_channel(record.id, record.topic, record.message_encoding, record.schema_id)
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    self.finished = True
        except Exception as exc:  # a truncated or damaged file: keep what was complete
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            self._stream.close()

    def _add_channel(self, channel_id: int, topic: str, message_encoding: str, schema_id: int) -> None:
        self.channels[channel_id] = topic
        self.encodings[topic] = message_encoding
        self._decoders[channel_id] = (topic, *_decoder(message_encoding, self._schemas.get(schema_id)))

    def _decoded(self, channel_id: int, log_time: int, data, wanted):
        """The messages of one message record (several for a batch of frames)."""
        topic, kind, decode = self._decoders.get(channel_id, (None, _UNKNOWN, None))
        self.message_records += 1
        if kind == _SINGLE:
            self.recovered += 1
            if wanted is None or topic in wanted:
                yield topic, log_time, decode(data)
        elif kind == _BATCH:
            if wanted is None or topic in wanted:
                frames = decode(data)
                self.recovered += len(frames)
                for frame in frames:
                    yield topic, int(frame["timestamp"] * 1e9), frame
            else:
                self.recovered += cdr.frame_count(data)
        else:
            self.undecoded += 1

    def _chunk_messages(self, chunk: Chunk, wanted):
        """The messages of one complete chunk, parsed with struct."""
        data = memoryview(_chunk_bytes(chunk))
        decoders = self._decoders
        end, offset = len(data), 0
        head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
        while offset + 9 <= end:
            opcode, length = head(data, offset)
            body = offset + 9
            offset = body + length
            if opcode == OP_MESSAGE:
                channel_id, _, log_time, _ = msg_head(data, body)
                topic, kind, decode = decoders.get(channel_id, (None, _UNKNOWN, None))
                if kind == _SINGLE:  # the common case inline: a function call per message costs
                    self.recovered += 1
                    self.message_records += 1
                    if wanted is None or topic in wanted:
                        yield topic, log_time, decode(data[body + 22:offset])
                else:
                    yield from self._decoded(channel_id, log_time, data[body + 22:offset], wanted)
            elif opcode == OP_CHANNEL:  # id u16, schema id u16, topic, message encoding, metadata
                channel_id, schema_id = _U16.unpack_from(data, body)[0], _U16.unpack_from(data, body + 2)[0]
                topic, at = _string(data, body + 4)
                self._add_channel(channel_id, topic, _string(data, at)[0], schema_id)
            elif opcode == OP_SCHEMA:  # id u16, name, encoding, data
                self._schemas[_U16.unpack_from(data, body)[0]] = _string(data, body + 2)[0]

    def status(self) -> str:
        if self.finished:
            return f"{self.recovered} messages, file finished"
        return (f"{self.recovered} messages recovered; the file was not finished "
                f"(cut short{': ' + self.error if self.error else ''})")


    @property
    def run_info(self) -> RunInfo:
        """The ``omr_rt.run`` metadata (read before the first message)."""
        return parse_run_metadata(self.metadata)

    @property
    def config_text(self) -> str | None:
        """The TOML of the run's effective config, if the file has it."""
        return self.metadata.get(CONFIG_METADATA, {}).get("toml")


def read_record(path: str | Path) -> tuple[RunRecord, McapLog]:
    """The state channel of a log as a RunRecord (for plots and comparisons)."""
    log = McapLog(path)
    rec = RecordBuilder()
    for _, _, msg in log.messages(topics=[STATE_TOPIC]):
        rec.add(msg["t"], **{name: msg.get(name, _ZERO) for name in STATE_FIELDS})  # older logs: no qddot_d
    if not len(rec):
        raise LogError(f"{path}: no {STATE_TOPIC} messages ({log.status()})")
    info = log.run_info
    return rec.build(info.controller, info.trajectory, info.dt_s, info.lower_bounds, info.upper_bounds), log
