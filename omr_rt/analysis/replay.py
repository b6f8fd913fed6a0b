"""A log read back as the daemon saw it: the report of ``omr-rt replay``.

Everything streams through the file once (:class:`~omr_rt.logs.reader.McapLog`),
so memory stays flat whatever the file size, and a file cut short by a crash
is read up to its last complete chunk. Received frames go through the
daemon's own hardware component (:class:`LogFeed`), so the report counts
invalid, foreign and inconsistent frames exactly as ``run --json`` does.
"""

from __future__ import annotations

import json
from collections import Counter

from .. import config as config_mod
from ..canbus import cansimple as cs
from ..canbus.budget import frame_bits
from ..daemon.hardware import OdriveAxes
from ..errors import LogError, OmrError
from ..logs.layout import (BOARDS_TOPIC, COMMANDS_TOPIC, EVENTS_TOPIC, FRAME_TOPICS, RX_TOPIC, STATE_TOPIC,
                           SUMMARY_METADATA,
                           TIMING_TOPIC, frame_record)
from ..logs.reader import McapLog
from ..metrics.runstats import RunStats
from .boards_report import BoardsReport


def stored_config(log: McapLog, required: bool = False) -> config_mod.Config:
    """The log's stored config; the defaults for a file without one (from can.logger, say),
    or LogError if ``required``."""
    text = log.config_text
    if text is None:
        if required:
            raise LogError(f"{log.path}: no omr_rt.config metadata; give --config")
        return config_mod.from_dict({})
    try:
        return config_mod.load_string(text, f"{log.path} (stored config)")
    except OmrError:
        if required:
            raise
        return config_mod.from_dict({})


class _NoBus:
    """The component needs a bus only to send; a log's replay sends nothing."""

    def send(self, msg):  # pragma: no cover - never called
        raise AssertionError("a replay must not send")


class LogFeed:
    """A log's received frames through the daemon's hardware component, on the daemon's clock:
    a frame's bus time in real time, the simulated time of the coming tick in lockstep."""

    def __init__(self, log: McapLog, config: config_mod.Config):
        info = log.run_info
        self.lockstep = info.mode == "lockstep"
        self.dt_s = info.dt_s
        self.hw = OdriveAxes.from_config(_NoBus(), config, lockstep=self.lockstep)
        self.steps = 0  # control steps seen so far

    def received(self, message: dict) -> None:
        now = self.steps * self.dt_s if self.lockstep else message["timestamp"]
        self.hw.handle_record(frame_record(message), now)

    def data_age(self, sent_stamp: float) -> float:
        """How old the oldest estimate in use was at ``sent_stamp`` [s], as the daemon's component says."""
        return self.hw.data_age(sent_stamp)


def report(path, bitrate: int | None = None) -> dict:
    """The summary keys of ``omr-rt run --json``, from a log, plus what only a log can tell."""
    log = McapLog(path)
    stats = feed = None
    by_id = {"rx": Counter(), "tx": Counter()}
    tx = bits = 0
    first_stamp = last_stamp = None
    events, faults, commands = [], [], []
    step_torques = 0  # Set_Input_Torque frames since the last control step
    torque_stamp = 0.0  # the bus time of the last of them
    boards = BoardsReport()
    for topic, _, msg in log.messages():
        if stats is None:  # the run's metadata precedes every message
            info = log.run_info
            stats = RunStats(info.controller, info.trajectory, info.dt_s, info.lower_bounds, info.upper_bounds)
            feed = LogFeed(log, stored_config(log))
        if topic == STATE_TOPIC:
            stats.add_state(msg["t"], tuple(msg["q"]), tuple(msg["qdot"]), tuple(msg["q_d"]), tuple(msg["tau"]))
            # a step's commands are the torque frames just before its state (not arming's zeros)
            stats.frames["torque_commands"] += min(3, step_torques)
            if step_torques:  # as the daemon measures it: the step's send against its estimates' bus times
                stats.add_data_age(feed.data_age(torque_stamp) * 1e6)
            step_torques = 0
            feed.steps += 1
        elif topic == TIMING_TOPIC:
            stats.add_timing(msg["wake_latency_us"], msg["compute_us"], msg["missed"])
        elif topic in FRAME_TOPICS:
            direction = "rx" if topic == RX_TOPIC else "tx"
            by_id[direction][msg["id"]] += 1
            if direction == "rx":
                feed.received(msg)
            else:
                tx += 1
                if msg["id"] & 0x1F == cs.SetInputTorque.CMD:
                    step_torques += 1
                    torque_stamp = msg["timestamp"]
            bits += frame_bits(0 if msg["is_rtr"] else msg["dlc"])
            stamp = msg["timestamp"]
            first_stamp = stamp if first_stamp is None else min(first_stamp, stamp)
            last_stamp = stamp if last_stamp is None else max(last_stamp, stamp)
        elif topic == EVENTS_TOPIC:
            events.append({"t": round(msg["t"], 6), "level": msg["level"], "event": msg["event"],
                           "detail": msg["detail"]})
            if msg["level"] == "fault":
                faults.append(msg["detail"])
        elif topic == BOARDS_TOPIC:
            boards.add(msg)
        elif topic == COMMANDS_TOPIC:
            commands.append({"t": round(msg["t"], 6), "source": msg["source"], "command": msg["command"],
                             "answer": msg["answer"]})
    if stats is None:
        raise LogError(f"{path}: no complete message ({log.status()})")
    recorded = json.loads(log.metadata.get(SUMMARY_METADATA, {}).get("json", "{}"))
    hw = feed.hw
    # the bus's own drops only the daemon could see
    stats.frames.update(rx=hw.rx, tx=tx, invalid=hw.invalid, foreign=hw.foreign, inconsistent=hw.inconsistent,
                        dropped=recorded.get("frames", {}).get("dropped", 0))
    span = (last_stamp - first_stamp) if first_stamp is not None and last_stamp > first_stamp else 0.0
    rate = bitrate or recorded.get("bitrate") or stored_config(log).can.bitrate
    exit_reason = recorded.get("exit_reason") or (f"fault: {faults[-1]}" if faults else
                                                   ("" if log.finished else "the file was not finished"))
    mode = log.run_info.mode
    return stats.result(
        log=str(path),
        log_dropped_batches=recorded.get("log_dropped_batches", 0),
        bus=recorded.get("bus", "?"),
        mode=mode,
        state=recorded.get("state", "?"),
        exit_reason=exit_reason,
        exit_code=recorded.get("exit_code"),
        warnings=recorded.get("warnings", []),
        recovered_messages=log.recovered,
        finished=log.finished,
        file_status=log.status(),
        frames_by_id={d: {f"0x{k:03X}": v for k, v in sorted(c.items())} for d, c in by_id.items()},
        # lockstep runs faster than real time: frames per second say nothing about the bus
        bus_load=round(bits / span / rate, 4) if span and rate and mode != "lockstep" else None,
        bitrate=rate,
        events=events,
        commands=commands,
        boards=boards.result(),
    )
