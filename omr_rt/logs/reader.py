"""Reading omr-rt MCAP logs, whole or cut short by a crash, in constant memory.

Records are read in file order with the mcap library's StreamReader, so no
summary or index is needed: a file whose writer died is read up to its last
complete chunk, and :class:`McapLog` says how many messages it recovered and
whether the file was finished (its footer present). The records inside a chunk
are parsed here with ``struct`` on the decompressed bytes (the library's
per-record objects cost more than the rest of a replay together).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import orjson
import zstandard
from mcap.records import Channel, Chunk, Footer, Message, Metadata
from mcap.stream_reader import StreamReader

from ..errors import LogError
from ..metrics.record import STATE_FIELDS, RecordBuilder, RunRecord
from .layout import CONFIG_METADATA, STATE_TOPIC, TIMING_TOPIC, RunInfo, parse_run_metadata
MAGIC = b"\x89MCAP0\r\n"
OP_CHANNEL, OP_MESSAGE = 0x04, 0x05
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U16, _U32 = struct.Struct("<H"), struct.Struct("<I")
_ZERO = (0.0, 0.0, 0.0)


def _chunk_bytes(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    if chunk.compression == "":
        return chunk.data
    raise LogError(f"unknown chunk compression {chunk.compression!r}")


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
        self.channels: dict[int, str] = {}
        self.metadata: dict[str, dict] = {}
        self.recovered = 0
        self.finished = False
        self.error: str | None = None

    def messages(self, topics=None, decode: bool = True):
        """Yield (topic, log_time_ns, message) in file order; message is a dict (or bytes)."""
        if self._stream.closed:  # else the closed file would read as an empty log
            raise LogError(f"{self.path}: read once already; open it again with McapLog() for another pass")
        wanted = set(topics) if topics else None
        loads = orjson.loads if decode else bytes
        try:
            for record in StreamReader(self._stream, emit_chunks=True, record_size_limit=1 << 30).records:
                if isinstance(record, Chunk):
                    yield from self._chunk_messages(record, wanted, loads)
                elif isinstance(record, Message):
                    topic = self.channels.get(record.channel_id)
                    self.recovered += 1
                    if wanted is None or topic in wanted:
                        yield topic, record.log_time, loads(record.data)
                elif isinstance(record, Channel):
                    self.channels[record.id] = record.topic
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    self.finished = True
        except Exception as exc:  # a truncated or damaged file: keep what was complete
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            self._stream.close()

    def _chunk_messages(self, chunk: Chunk, wanted, loads):
        """The messages of one complete chunk, parsed with struct."""
        data = memoryview(_chunk_bytes(chunk))
        channels = self.channels
        end, offset = len(data), 0
        head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
        while offset + 9 <= end:
            opcode, length = head(data, offset)
            body = offset + 9
            offset = body + length
            if opcode == OP_MESSAGE:
                channel_id, _, log_time, _ = msg_head(data, body)
                topic = channels.get(channel_id)
                self.recovered += 1
                if wanted is None or topic in wanted:
                    yield topic, log_time, loads(data[body + 22:offset])
            elif opcode == OP_CHANNEL:  # id u16, schema id u16, topic (u32 length + UTF-8), ...
                channel_id = _U16.unpack_from(data, body)[0]
                size = _U32.unpack_from(data, body + 4)[0]
                channels[channel_id] = bytes(data[body + 8:body + 8 + size]).decode()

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
