"""The CDR codecs of the log against literal bytes and against mcap-ros2-support's own
serializer and decoder (an independent implementation of the same ros2msg schemas)."""

import math
import struct

import pytest
from hypothesis import given, settings, strategies as st
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from omr_rt.canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_RTR
from omr_rt.logs import cdr
from omr_rt.logs.layout import BOARD_FIELDS, CHANNELS, frame_message

# two frames, written out by hand: XCDR1 little-endian, fields aligned from after the 4-byte header
FRAMES_TABLE = (
    "00010000" "02000000" "00000000"          # header; 2 frames; pad to 8 for the float64
    "000000000000f83f" "09000000" "000000" "08" "08000000" "0102030405060708" "00000000"  # 1.5 s, 0x009, dlc 8
    "0000000000000040" "ffffff1f" "010100" "04" "00000000"  # 2.0 s, extended RTR, dlc 4, no data
)
FRAME_RECORDS = [(1.5, 0x009, 0, 8, bytes(range(1, 9))), (2.0, 0x1FFFFFFF, FLAG_RTR | FLAG_EXTENDED, 4, b"")]


def ros2(codec):
    """mcap-ros2-support's (decoder, serializer) for a codec's schema."""
    return (generate_dynamic(codec.name, codec.definition)[codec.name],
            serialize_dynamic(codec.name, codec.definition)[codec.name])


def as_dict(decoded) -> dict:
    """A message decoded by mcap_ros2 as plain values (its uint8[] are bytes, nested types objects)."""
    out = {}
    for name in decoded.__slots__:
        value = getattr(decoded, name)
        if isinstance(value, (bytes, bytearray)):
            value = list(value)
        elif isinstance(value, list) and value and hasattr(value[0], "__slots__"):
            value = [as_dict(v) for v in value]
        out[name] = value
    return out


def test_frames_literal_bytes():
    data = cdr.encode_frame_records(FRAME_RECORDS)
    assert data.hex() == FRAMES_TABLE
    assert cdr.frame_count(data) == 2
    assert cdr.CODECS["/can/rx"].decode(memoryview(data)) == [
        frame_message(1.5, 0x009, bytes(range(1, 9)), False, False, False, 8),
        frame_message(2.0, 0x1FFFFFFF, b"", True, True, False, 4)]


def test_sent_frames_share_their_stamp():
    data = cdr.encode_frame_records([(0x00E, 0, 4, b"\x00\x00\x80\x3e")] * 2, common_stamp=3.25)
    assert [f["timestamp"] for f in cdr.CODECS["/can/tx"].decode(memoryview(data))] == [3.25, 3.25]


def test_state_literal_bytes():
    message = {"t": 1.0, **{name: [0.0, 0.5, -2.0] for name in ("q", "qdot", "q_d", "qdot_d", "qddot_d", "tau")}}
    data = cdr.CODECS["/omr/state"].encode(message)
    assert data[:4] == b"\x00\x01\x00\x00" and len(data) == 4 + 19 * 8
    assert struct.unpack("<19d", data[4:]) == (1.0,) + (0.0, 0.5, -2.0) * 6


def fields_of(definition: str) -> list[str]:
    """The field names of a ros2msg text's first type."""
    first = definition.split("=" * 80)[0]
    return [line.split()[1] for line in first.splitlines() if line.strip() and not line.startswith("#")]


def test_every_json_field_is_in_the_cdr_schema_but_the_recomputable_ones():
    """A field added to a JSON schema (a merge, say) fails here until its CDR codec has it too."""
    for topic, codec in cdr.CODECS.items():
        json_fields = set(CHANNELS[topic]["properties"]) - set(cdr.LEFT_OUT.get(topic, ()))
        definition = codec.definition.split("MSG: " + cdr.FRAME_NAME)[1] if codec.batch else codec.definition
        assert set(fields_of(definition)) == json_fields, topic
    assert fields_of(cdr.FRAMES.definition) == ["frames"]


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec3 = st.lists(finite, min_size=3, max_size=3)
frames = st.lists(st.tuples(finite, st.integers(0, (1 << 29) - 1), st.integers(0, 7), st.integers(0, 15),
                            st.binary(max_size=64)), max_size=8)


@settings(max_examples=200, deadline=None)
@given(frames)
def test_frames_round_trip_and_match_mcap_ros2(records):
    codec = cdr.CODECS["/can/rx"]
    decoder, serializer = ros2(codec)
    data = cdr.encode_frame_records(records)
    expected = [frame_message(ts, ident, data_, bool(flags & FLAG_RTR), bool(flags & FLAG_EXTENDED),
                              bool(flags & FLAG_ERROR), dlc) for ts, ident, flags, dlc, data_ in records]
    assert codec.decode(memoryview(data)) == expected
    assert as_dict(decoder(data))["frames"] == expected
    assert serializer({"frames": [dict(f, data=bytes(f["data"])) for f in expected]}) == data
    assert codec.encode({"frames": expected}) == data


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({"t": finite, **{n: vec3 for n in ("q", "qdot", "q_d", "qdot_d", "qddot_d", "tau")}}),
       st.fixed_dictionaries({"tick": st.integers(0, 1 << 62), "wake_latency_us": finite, "compute_us": finite,
                              "missed": st.integers(0, (1 << 32) - 1), "data_age_us": finite}))
def test_state_and_timing_round_trip_and_match_mcap_ros2(state, timing):
    for topic, message in (("/omr/state", state), ("/omr/timing", timing)):
        codec = cdr.CODECS[topic]
        decoder, serializer = ros2(codec)
        data = codec.encode(message)
        assert codec.decode(memoryview(data)) == message
        assert as_dict(decoder(data)) == message
        assert serializer(message) == data


@settings(max_examples=200, deadline=None)
@given(finite, st.lists(st.text(), min_size=3, max_size=3))
def test_events_and_commands_round_trip_and_match_mcap_ros2(t, texts):
    texts = [s.replace("\0", "") for s in texts]  # a CDR string ends at its NUL
    for topic in ("/omr/events", "/omr/commands"):
        codec = cdr.CODECS[topic]
        names = [n for n in CHANNELS[topic]["properties"] if n != "t"]
        message = {"t": t, **dict(zip(names, texts))}
        decoder, serializer = ros2(codec)
        data = codec.encode(message)
        assert codec.decode(memoryview(data)) == message
        assert as_dict(decoder(data)) == message
        assert serializer(message) == data


def test_nan_survives_where_json_writes_null():
    codec = cdr.CODECS["/omr/timing"]
    back = codec.decode(memoryview(codec.encode({"tick": 1, "wake_latency_us": math.nan, "compute_us": 1.0,
                                                 "missed": 0, "data_age_us": 500.0})))
    assert math.isnan(back["wake_latency_us"])


def test_unknown_field_type_is_refused():
    with pytest.raises(KeyError):
        cdr.fixed_codec("x/msg/Y", (("a", "float128", 1),))


@settings(max_examples=200, deadline=None)
@given(finite, st.integers(0, 63), st.lists(st.one_of(st.none(), finite), min_size=10, max_size=10),
       st.integers(-1, (1 << 32) - 1), st.integers(-1, (1 << 32) - 1))
def test_board_telemetry_round_trips_with_its_nulls_and_error_names(t, node, numbers, active, disarm):
    """/omr/boards: a null (not yet reported) travels as NaN and reads back as null; the error names
    are decoded from the bits, as the JSON encoding writes them."""
    from omr_rt.logs.layout import board_message

    message = board_message(t, node, tuple(math.nan if v is None else v for v in numbers) + (active, disarm))
    assert [message[n] for n, _ in BOARD_FIELDS] == numbers
    codec = cdr.CODECS["/omr/boards"]
    data = codec.encode(message)
    assert codec.decode(memoryview(data)) == message
    decoder, _ = ros2(codec)
    theirs = as_dict(decoder(data))
    assert theirs["active_errors"] == active and theirs["node"] == node
    assert [None if math.isnan(theirs[n]) else theirs[n] for n, _ in BOARD_FIELDS] == numbers
    assert len(data) == 4 + 8 + 4 + 4 + 10 * 8 + 2 * 8  # t, node (+4 pad to the first float64), numbers, bits


def test_a_frame_added_alone_reads_back_in_either_encoding(tmp_path):
    """LogWriter.add takes a frame message on a frame topic whatever the encoding (a CDR file holds
    it as a batch of one), so a tool that copies a log frame by frame needs no case of its own."""
    from omr_rt.logs.reader import McapLog
    from omr_rt.logs.writer import LogWriter

    frame = frame_message(1.5, 0x009, bytes(range(8)), False, False, False, 8)
    for encoding in ("cdr", "json"):
        path = tmp_path / f"{encoding}.mcap"
        writer = LogWriter(path, encoding=encoding)
        writer.add("/can/rx", 1_500_000_000, frame)
        writer.finish()
        assert [m for _, _, m in McapLog(path).messages(topics=["/can/rx"])] == [frame], encoding
