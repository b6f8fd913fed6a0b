"""Reading omr-rt MCAP logs, whole or cut short by a crash, in constant memory.

Records are read in file order, so no summary or index is needed: a file
whose writer died is read up to its last complete chunk, and :class:`McapLog`
says how many messages it recovered and whether the file was finished (its
footer present). The records are parsed here with ``struct`` (the mcap
library's StreamReader builds an object per record, a MessageIndex entry
included, which cost more than the rest of a replay together); the message
indexes are skipped unread.

Both encodings read as the same dicts (the fields of the JSON schemas in
:mod:`omr_rt.logs.layout`): JSON with orjson, CDR with the codecs of
:mod:`omr_rt.logs.cdr`. A CDR message holding a tick's frames is handed out a
frame at a time, each with its own bus time as ``log_time``, exactly as a JSON
file has them; :attr:`McapLog.recovered` counts frames, not batches.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import orjson
import zstandard

from ..errors import LogError
from ..metrics.record import STATE_FIELDS, RecordBuilder, RunRecord
from . import cdr
from .layout import CONFIG_METADATA, STATE_TOPIC, TIMING_TOPIC, RunInfo, parse_run_metadata

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0C
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start and end time, uncompressed size and crc
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_ZERO = (0.0, 0.0, 0.0)
_RECORD_LIMIT = 1 << 30
_SINGLE, _BATCH, _UNKNOWN = 0, 1, 2


class EndOfFile(Exception):
    """The file ends inside a record: it was cut short."""


def _chunk_bytes(body: memoryview) -> bytes:
    """A Chunk record's records, decompressed."""
    _, _, uncompressed_size, _ = _CHUNK_HEAD.unpack_from(body)
    compression, at = _string(body, 28)
    size = _U64.unpack_from(body, at)[0]
    data = body[at + 8:at + 8 + size]
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=uncompressed_size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    if compression == "":
        return bytes(data)
    raise LogError(f"unknown chunk compression {compression!r}")


def _map(data, offset: int) -> dict[str, str]:
    """A u32-length-prefixed map of strings."""
    end = offset + 4 + _U32.unpack_from(data, offset)[0]
    out, at = {}, offset + 4
    while at < end:
        key, at = _string(data, at)
        out[key], at = _string(data, at)
    return out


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
        self.encodings: dict[str, str] = {}  # topic -> message encoding
        self._schemas: dict[int, str] = {}  # id -> name
        self._decoders: dict[int, tuple] = {}  # channel id -> (topic, kind, decode)
        self.metadata: dict[str, dict] = {}
        self.recovered = 0  # messages, a batch of frames counting as its frames
        self.message_records = 0  # MCAP message records read (a batch of frames is one)
        self.finished = False
        self.error: str | None = None

    def messages(self, topics=None):
        """Yield (topic, log_time_ns, message dict) in file order, a frame at a time."""
        if self._stream.closed:  # else the closed file would read as an empty log
            raise LogError(f"{self.path}: read once already; open it again with McapLog() for another pass")
        wanted = set(topics) if topics else None
        try:
            yield from self._records(wanted)
        except Exception as exc:  # a truncated or damaged file: keep what was complete
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            self._stream.close()

    def _records(self, wanted):
        """The file's records in order; a chunk's messages as they are met."""
        stream = self._stream
        stream.seek(len(MAGIC))
        read, head = stream.read, _RECORD_HEAD.unpack
        while True:
            first = read(9)
            if len(first) < 9:
                raise EndOfFile()
            opcode, length = head(first)
            if length > _RECORD_LIMIT:
                raise LogError(f"a record of {length} bytes at offset {stream.tell() - 9}: the file is damaged")
            if opcode not in (OP_CHUNK, OP_MESSAGE, OP_SCHEMA, OP_CHANNEL, OP_METADATA, OP_FOOTER):
                stream.seek(length, 1)  # message indexes, the summary: not needed
                continue
            body = memoryview(read(length))
            if len(body) < length:
                raise EndOfFile()
            if opcode == OP_CHUNK:
                yield from self._chunk_messages(body, wanted)
            elif opcode == OP_MESSAGE:
                channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body)
                yield from self._decoded(channel_id, log_time, body[22:], wanted)
            elif opcode == OP_METADATA:
                name, at = _string(body, 0)
                self.metadata[name] = _map(body, at)
            elif opcode == OP_FOOTER:
                self.finished = True
                return
            else:
                self._schema_or_channel(opcode, body, 0)

    def _schema_or_channel(self, opcode: int, data, body: int) -> None:
        if opcode == OP_CHANNEL:  # id u16, schema id u16, topic, message encoding, metadata
            channel_id, schema_id = _U16.unpack_from(data, body)[0], _U16.unpack_from(data, body + 2)[0]
            topic, at = _string(data, body + 4)
            self._add_channel(channel_id, topic, _string(data, at)[0], schema_id)
        else:  # schema: id u16, name, encoding, data
            self._schemas[_U16.unpack_from(data, body)[0]] = _string(data, body + 2)[0]

    def _add_channel(self, channel_id: int, topic: str, message_encoding: str, schema_id: int) -> None:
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
        # else: a channel in an encoding this reader does not know (its messages are skipped)

    def _chunk_messages(self, chunk: memoryview, wanted):
        """The messages of one complete chunk."""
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
            elif opcode == OP_CHANNEL or opcode == OP_SCHEMA:
                self._schema_or_channel(opcode, data, body)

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


def read_timing(path: str | Path) -> dict:
    """The /omr/timing channel of a log as arrays (for plots): tick and each figure [us]."""
    rows: dict[str, list] = {}
    for _, _, msg in McapLog(path).messages(topics=[TIMING_TOPIC]):
        for key, value in msg.items():
            rows.setdefault(key, []).append(value)
    return {key: np.asarray(values, dtype=float) for key, values in rows.items()}
