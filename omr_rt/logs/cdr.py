"""The binary encoding of the log's channels: ROS 2 CDR with ``ros2msg`` schemas in the file.

Foxglove, ``mcap_ros2.decoder`` and ``ros2 bag`` decode these messages from the
schemas the file carries, with no code of this project. The codecs here are
plain ``struct`` (little-endian XCDR1: a 4-byte encapsulation header, every
field aligned to its size counted from after the header); the mcap-ros2-support
library's own dynamic codec does the same 10-20 times slower, so it serves as
the tests' independent decoder (as cantools does for the CAN codec).

Per channel (:data:`CODECS`, keyed by topic; a channel without an entry is
written as JSON in a CDR file too, so a new channel can join the layout before
it has a codec):

  /omr/state    t, q, qdot, q_d, qdot_d, qddot_d, tau, all float64. tau_ct,
                tau_lv, f and a are left out: ``replay --rerun`` recomputes them.
  /omr/timing   tick, wake_latency_us, compute_us, missed, data_age_us
  /omr/events, /omr/commands   float64 t and strings
  /omr/boards   t, node, the telemetry as float64 (NaN until reported: JSON's null), the error bits
                as int64; their names (``errors``, ``disarm``) are left out and decoded from the bits
  /can/rx, /can/tx   :data:`FRAMES`, the frames of one tick in one message
                (each with its float64 bus timestamp [s], the time JSON logs keep).

Nothing here runs in the real-time loop: the logger process encodes, readers decode.
"""

from __future__ import annotations

import struct
from typing import Callable, NamedTuple

from ..canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_RTR
from .layout import (BOARD_FIELDS, BOARDS_TOPIC, COMMANDS_TOPIC, EVENTS_TOPIC, RX_TOPIC, STATE_TOPIC, TIMING_TOPIC,
                     TX_TOPIC, board_message)

MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation, no options
_HEAD = len(HEADER)

_FIXED = {"float64": ("d", 8), "float32": ("f", 4), "int64": ("q", 8), "uint64": ("Q", 8),
          "int32": ("i", 4), "uint32": ("I", 4), "uint8": ("B", 1), "bool": ("?", 1)}


class Codec(NamedTuple):
    """One channel's message type: its ros2msg schema and the struct code both ways."""

    name: str  # the schema name, ROS 2 style ("omr_rt/msg/State")
    definition: str  # ros2msg text, with the types it uses appended after "=====" lines
    encode: Callable[[dict], bytes]
    decode: Callable[[memoryview], dict | list]  # a list of messages for a batch (FRAMES)
    batch: bool = False


def _definition(fields) -> str:
    return "".join(f"{typ}{f'[{count}]' if count > 1 else ''} {name}\n" for name, typ, count in fields)


def fixed_codec(name: str, fields) -> Codec:
    """A message of fixed-size fields only: ``fields`` are (name, type, count), count > 1 an array."""
    fmt, offset, names = "<", 0, []
    for field, typ, count in fields:
        code, size = _FIXED[typ]
        pad = -offset % size
        fmt += "x" * pad + (f"{count}{code}" if count > 1 else code)
        offset += pad + size * count
        names.append((field, count))
    layout = struct.Struct(fmt)
    pack, unpack = layout.pack, layout.unpack_from
    slices, at = [], 0
    for field, count in names:
        slices.append((field, at, at + count if count > 1 else None))
        at += count

    def encode(message: dict) -> bytes:
        values = []
        for field, count in names:
            values.extend(message[field]) if count > 1 else values.append(message[field])
        return HEADER + pack(*values)

    def decode(data) -> dict:
        values = unpack(data, _HEAD)
        return {field: (list(values[a:b]) if b is not None else values[a]) for field, a, b in slices}

    return Codec(name, _definition(fields), encode, decode)


_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")


def strings_codec(name: str, strings) -> Codec:
    """A message of ``float64 t`` and then strings (rare messages: events, commands)."""
    fields = (("t", "float64", 1),) + tuple((s, "string", 1) for s in strings)

    def encode(message: dict) -> bytes:
        out = bytearray(HEADER)
        out += _F64.pack(message["t"])
        for field in strings:
            text = message[field].encode()
            out += b"\0" * (-(len(out) - _HEAD) % 4)
            out += _U32.pack(len(text) + 1) + text + b"\0"
        return bytes(out)

    def decode(data) -> dict:
        message = {"t": _F64.unpack_from(data, _HEAD)[0]}
        offset = _HEAD + 8
        for field in strings:
            offset += -(offset - _HEAD) % 4
            size = _U32.unpack_from(data, offset)[0]
            message[field] = bytes(data[offset + 4:offset + 3 + size]).decode()
            offset += 4 + size
        return message

    return Codec(name, _definition(fields), encode, decode)


# -- the frames of one tick --------------------------------------------------------------

FRAME_NAME = "omr_rt/CanFrame"
_FRAME_HEAD = struct.Struct("<dI???BI")  # timestamp, id, is_rtr, is_extended, is_error, dlc, len(data)
_PADS = [b"\0" * (-n % 8) for n in range(8)]


def encode_frame_records(frames, common_stamp: float | None = None) -> bytes:
    """A tick's frame records (:mod:`omr_rt.canbus.frames`) as one message. Received frames
    carry their own timestamps; sent ones are (id, flags, dlc, data) with their ``common_stamp``."""
    parts = [HEADER, _U32.pack(len(frames)), b"\0\0\0\0" if frames else b""]  # the first float64 aligned to 8
    head = _FRAME_HEAD.pack
    for frame in frames:
        if common_stamp is None:
            stamp, ident, flags, dlc, data = frame
        else:
            stamp, (ident, flags, dlc, data) = common_stamp, frame
        parts.append(head(stamp, ident, bool(flags & FLAG_RTR), bool(flags & FLAG_EXTENDED),
                          bool(flags & FLAG_ERROR), dlc, len(data)))
        parts.append(data)
        parts.append(_PADS[(20 + len(data)) % 8])
    if frames:
        parts.pop()  # no padding after the last element
    return b"".join(parts)


def _encode_frames(message: dict) -> bytes:
    """A FRAMES message from its dict (the frames as :func:`_decode_frames` gives them)."""
    return encode_frame_records([(f["timestamp"], f["id"], (FLAG_RTR if f["is_rtr"] else 0)
                                  | (FLAG_EXTENDED if f["is_extended"] else 0) | (FLAG_ERROR if f["is_error"] else 0),
                                  f["dlc"], bytes(f["data"])) for f in message["frames"]])


def _decode_frames(data) -> list:
    """Frame dicts with the keys and types of a JSON log's frame messages."""
    count = _U32.unpack_from(data, _HEAD)[0]
    offset, frames = _HEAD + 8, []
    head = _FRAME_HEAD.unpack_from
    for _ in range(count):
        stamp, ident, rtr, ext, err, dlc, size = head(data, offset)
        start = offset + 20
        frames.append({"timestamp": stamp, "id": ident, "is_rtr": rtr, "is_extended": ext, "is_error": err,
                       "dlc": dlc, "data": list(data[start:start + size])})
        offset = start + size + (-(20 + size) % 8)
    return frames


def frame_count(data) -> int:
    """How many frames a FRAMES message holds, without decoding them."""
    return _U32.unpack_from(data, _HEAD)[0]


FRAME_FIELDS = (("timestamp", "float64", 1), ("id", "uint32", 1), ("is_rtr", "bool", 1),
                ("is_extended", "bool", 1), ("is_error", "bool", 1), ("dlc", "uint8", 1))
FRAMES = Codec(
    "omr_rt/msg/CanFrames",
    "# the frames of one control tick, in the order they were seen\n"
    f"{FRAME_NAME}[] frames\n"
    + "=" * 80 + f"\nMSG: {FRAME_NAME}\n"
    "# a classical CAN frame, fields as ROS 2 can_msgs/msg/Frame; timestamp: bus time [s]\n"
    + _definition(FRAME_FIELDS) + "uint8[] data\n",
    _encode_frames, _decode_frames, batch=True)

def _board_codec() -> Codec:
    """/omr/boards: null numbers travel as NaN; the names of the error bits are decoded from them,
    so a message reads back as the JSON encoding writes it."""
    numbers = tuple(name for name, _ in BOARD_FIELDS)
    fixed = fixed_codec("omr_rt/msg/Board", (("t", "float64", 1), ("node", "uint32", 1))
                        + tuple((n, "float64", 1) for n in numbers)
                        + (("active_errors", "int64", 1), ("disarm_reason", "int64", 1)))
    nan = float("nan")

    def encode(message: dict) -> bytes:
        return fixed.encode({**message, **{n: nan if message[n] is None else message[n] for n in numbers}})

    def decode(data) -> dict:
        m = fixed.decode(data)
        return board_message(m["t"], m["node"], tuple(m[n] for n in numbers) + (m["active_errors"],
                                                                                 m["disarm_reason"]))

    return Codec(fixed.name, fixed.definition, encode, decode)


_VEC3 = ("q", "qdot", "q_d", "qdot_d", "qddot_d", "tau")

CODECS: dict[str, Codec] = {
    STATE_TOPIC: fixed_codec("omr_rt/msg/State", (("t", "float64", 1),) + tuple((n, "float64", 3) for n in _VEC3)),
    RX_TOPIC: FRAMES,
    TX_TOPIC: FRAMES,
    TIMING_TOPIC: fixed_codec("omr_rt/msg/Timing", (("tick", "int64", 1), ("wake_latency_us", "float64", 1),
                                                    ("compute_us", "float64", 1), ("missed", "uint32", 1),
                                                    ("data_age_us", "float64", 1))),
    EVENTS_TOPIC: strings_codec("omr_rt/msg/Event", ("level", "event", "detail")),
    COMMANDS_TOPIC: strings_codec("omr_rt/msg/Command", ("source", "command", "answer")),
    BOARDS_TOPIC: _board_codec(),
}
LEFT_OUT = {STATE_TOPIC: ("tau_ct", "tau_lv", "f", "a"), BOARDS_TOPIC: ("errors", "disarm")}  # JSON fields a CDR message does not carry
DECODERS = {codec.name: codec for codec in CODECS.values()}  # by schema name, for readers
