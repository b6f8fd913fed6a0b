"""``omr-rt replay --to-bus``: a log's frames onto a bus with their recorded spacing."""

from __future__ import annotations

import time

import can

from ..logs.canformat import frame_to_message
from ..logs.layout import FRAME_COUNTS_METADATA, FRAME_TOPICS, RX_TOPIC, TX_TOPIC
from ..logs.reader import McapLog

DIRECTIONS = {"rx": (RX_TOPIC,), "tx": (TX_TOPIC,), "both": FRAME_TOPICS}


def frames(path, direction: str = "both"):
    """The recorded frames as python-can messages, in file order."""
    for topic, _, frame in McapLog(path).messages(topics=DIRECTIONS[direction]):
        yield frame_to_message(topic, frame)


def count_frames(path, direction: str = "both") -> int | None:
    """Frames in a finished file, from its metadata or summary (cheap); None for a file cut short.
    A CDR file holds a tick's frames per message: its frame counts are metadata written at the end."""
    from mcap.reader import make_reader

    topics = set(DIRECTIONS[direction])
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            counts = next((m.metadata for m in reader.iter_metadata() if m.name == FRAME_COUNTS_METADATA), None)
    except Exception:
        return None
    if summary is None or summary.statistics is None:
        return None
    if counts is not None:
        return sum(int(counts.get(topic, 0)) for topic in topics)
    ids = [cid for cid, ch in summary.channels.items() if ch.topic in topics]  # older files: a frame a message
    return sum(summary.statistics.channel_message_counts.get(cid, 0) for cid in ids)


def to_bus(path, bus: can.BusABC, direction: str = "both", speed: float = 1.0, progress=None) -> dict:
    """Send the recorded frames with their recorded spacing (divided by ``speed``)."""
    sent = 0
    start_wall = first_stamp = None
    for msg in frames(path, direction):
        if first_stamp is None:
            first_stamp, start_wall = msg.timestamp, time.monotonic()
        delay = start_wall + (msg.timestamp - first_stamp) / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        bus.send(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                             is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame,
                             dlc=msg.dlc, data=msg.data))
        sent += 1
        if progress is not None:
            progress(1)
    return {"sent": sent, "speed": speed, "direction": direction}
