"""The project's MCAP files as a python-can log format (suffix ``.mcap``).

Registered through python-can's ``can.io.message_writer`` and
``can.io.message_reader`` entry points, so ``can.LogReader("run.mcap")``,
``can.Logger("out.mcap")``, ``python -m can.logger -f out.mcap``,
``python -m can.logconvert run.mcap run.asc`` and ``python -m can.player
run.mcap`` work. Frames go to ``/can/rx`` or ``/can/tx`` by ``msg.is_rx``, in
JSON, one message per frame (``[logging] encoding = "json"``'s layout), so
``omr-rt replay`` reads them; the reader reads the daemon's files in either
encoding, a frame at a time.
"""

from __future__ import annotations

import can
from can.io.generic import MessageReader, SizedMessageWriter

from ..canbus.frames import from_message
from .layout import FRAME_TOPICS, RX_TOPIC, SOURCE_METADATA, TX_TOPIC
from .reader import McapLog
from .writer import LogWriter


class McapCanWriter(SizedMessageWriter):
    def __init__(self, file, **kwargs):
        if not isinstance(file, (str, bytes)) and not hasattr(file, "__fspath__"):
            raise ValueError("the MCAP writer needs a file name")
        self._writer = LogWriter(file, encoding="json")
        self._writer.add_metadata(SOURCE_METADATA, {"writer": "python-can"})

    def on_message_received(self, msg: can.Message) -> None:
        self._writer.add_frames(RX_TOPIC if msg.is_rx else TX_TOPIC, [from_message(msg)])

    def file_size(self) -> int:
        return self._writer.bytes_written()

    def stop(self) -> None:
        self._writer.finish()


def frame_to_message(topic: str, frame: dict) -> can.Message:
    return can.Message(timestamp=frame["timestamp"], arbitration_id=frame["id"],
                       is_extended_id=frame["is_extended"], is_remote_frame=frame["is_rtr"],
                       is_error_frame=frame["is_error"], dlc=frame["dlc"],
                       data=bytes(frame["data"]) if not frame["is_rtr"] else None,
                       is_rx=topic == RX_TOPIC)


class McapCanReader(MessageReader):
    """Every frame of /can/rx and /can/tx, in file order (the order they were seen)."""

    def __init__(self, file, **kwargs):
        self.log = McapLog(file)

    def __iter__(self):
        for topic, _, frame in self.log.messages(topics=FRAME_TOPICS):
            yield frame_to_message(topic, frame)

    def stop(self) -> None:
        pass
