"""A log written again in another encoding, through the logger's own write path: the records
the daemon handed over, rebuilt from the messages, go to :func:`omr_rt.logs.logger.write_records`."""

from __future__ import annotations

import json

from omr_rt.canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_RTR
from omr_rt.logs.layout import (BOARD_FIELDS, BOARDS_TOPIC, COMMANDS_TOPIC, EVENTS_TOPIC, FRAME_COUNTS_METADATA,
                                RX_TOPIC, STATE_TOPIC, TIMING_TOPIC, TX_TOPIC, board_record, command_record,
                                event_record, frames_received, frames_sent, state_record, timing_record)
from omr_rt.logs.logger import write_records
from omr_rt.logs.reader import McapLog
from omr_rt.logs.writer import LogWriter

ZERO = (0.0, 0.0, 0.0)


def _flags(msg: dict) -> int:
    return (FLAG_EXTENDED if msg["is_extended"] else 0) | (FLAG_RTR if msg["is_rtr"] else 0) \
        | (FLAG_ERROR if msg["is_error"] else 0)


def relog(src, dst, encoding: str) -> None:
    log = McapLog(src)
    writer = None
    written: set[str] = set()
    batch: list = []  # consecutive frames of one direction (sent ones: of one stamp)
    batch_topic = None

    def flush_batch():
        nonlocal batch, batch_topic
        if batch_topic == RX_TOPIC:
            write_records(writer, [frames_received([(m["timestamp"], m["id"], _flags(m), m["dlc"], bytes(m["data"]))
                                                    for m in batch])])
        elif batch_topic == TX_TOPIC:
            write_records(writer, [frames_sent([(m["id"], _flags(m), m["dlc"], bytes(m["data"])) for m in batch],
                                               batch[0]["timestamp"])])
        batch, batch_topic = [], None

    for topic, ns, m in log.messages():
        if writer is None:  # the metadata before the first message: config and run
            writer = LogWriter(dst, encoding=encoding)
            for name, data in log.metadata.items():
                writer.add_metadata(name, data)
                written.add(name)
        same_tick = topic == batch_topic and (topic == RX_TOPIC or m["timestamp"] == batch[0]["timestamp"])
        if batch and not same_tick:
            flush_batch()
        if topic in (RX_TOPIC, TX_TOPIC):
            batch.append(m)
            batch_topic = topic
        elif topic == STATE_TOPIC:
            write_records(writer, [state_record(ns, m["t"], m["q"], m["qdot"], m["q_d"], m["qdot_d"], m["qddot_d"],
                                                m["tau"], m.get("tau_ct", ZERO), m.get("tau_lv", ZERO),
                                                m.get("f", ZERO), m.get("a", ZERO))])
        elif topic == TIMING_TOPIC:
            write_records(writer, [timing_record(ns, m["tick"], m["wake_latency_us"], m["compute_us"], m["missed"],
                                                 m.get("data_age_us", 0.0))])
        elif topic == EVENTS_TOPIC:
            write_records(writer, [event_record(ns, m["t"], m["level"], m["event"], m["detail"])])
        elif topic == COMMANDS_TOPIC:
            entry = json.dumps({"wall_ns": ns, "source": m["source"], "command": m["command"], "answer": m["answer"]})
            write_records(writer, [command_record(m["t"], entry.encode())])
        elif topic == BOARDS_TOPIC:
            values = tuple(float("nan") if m[n] is None else m[n] for n, _ in BOARD_FIELDS)
            write_records(writer, [board_record(ns, m["t"], m["node"], values + (m["active_errors"],
                                                                                 m["disarm_reason"]))])
    if batch:
        flush_batch()
    for name, data in log.metadata.items():  # what came after the messages: the run's summary
        if name not in written and name != FRAME_COUNTS_METADATA:
            writer.add_metadata(name, data)
    writer.finish()
