"""Getting answers out of a log: report, controller re-run, re-injection onto a bus.

Everything streams through the file once (:class:`~omr_rt.logread.McapLog`),
so memory stays flat whatever the file size, and a file cut short by a crash
is read up to its last complete chunk.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter

import can

from . import cansimple as cs
from . import config as config_mod
from .budget import frame_bits
from .canio import frame_to_message
from .controllers import make_controller
from .errors import LogError, ProtocolError
from .estimation import WheelOdometry
from .hardware import OdriveAxes
from .logread import RUN_METADATA, McapLog
from .model import RobotModel
from .runstats import RunStats
from .trajectories import Hold, make_trajectory

SUMMARY_METADATA = "omr_rt.summary"
FRAME_TOPICS = ("/can/rx", "/can/tx")


def _run_info(log: McapLog) -> dict:
    info = log.metadata.get(RUN_METADATA, {})
    return {
        "controller": info.get("controller", "?"),
        "trajectory": info.get("trajectory", "?"),
        "dt_s": float(info.get("dt_s", "0.001") or 0.001),
        "lower": json.loads(info.get("lower_bounds", "[0, 0, 0]")),
        "upper": json.loads(info.get("upper_bounds", "[0, 0, 0]")),
        "mode": info.get("mode", "?"),
    }


def report(path, bitrate: int | None = None) -> dict:
    """The summary keys of ``omr-rt run --json``, from a log, plus what only a log can tell."""
    log = McapLog(path)
    stats = None
    by_id = {"rx": Counter(), "tx": Counter()}
    invalid = foreign = 0
    nodes = None
    bits = 0
    first_stamp = last_stamp = None
    events, faults = [], []
    step_torques = 0  # Set_Input_Torque frames since the last control step
    for topic, _, msg in log.messages():
        if stats is None:  # the run metadata precedes every message
            info = _run_info(log)
            stats = RunStats(info["controller"], info["trajectory"], info["dt_s"], info["lower"], info["upper"])
            nodes = set(_stored_config(log).can.node_ids)
        if topic == "/omr/state":
            stats.add_state(msg["t"], tuple(msg["q"]), tuple(msg["qdot"]), tuple(msg["q_d"]), tuple(msg["tau"]))
            # a step's commands are the torque frames just before its state (not arming's zeros)
            stats.frames["torque_commands"] += min(3, step_torques)
            step_torques = 0
        elif topic == "/omr/timing":
            stats.add_timing(msg["wake_latency_us"], msg["compute_us"], msg["missed"])
        elif topic in FRAME_TOPICS:
            direction = topic[-2:]
            by_id[direction][msg["id"]] += 1
            stats.frames[direction] += 1
            if direction == "tx" and msg["id"] & 0x1F == cs.SetInputTorque.CMD:
                step_torques += 1
            bits += frame_bits(0 if msg["is_rtr"] else msg["dlc"])
            stamp = msg["timestamp"]
            first_stamp = stamp if first_stamp is None else min(first_stamp, stamp)
            last_stamp = stamp if last_stamp is None else max(last_stamp, stamp)
            if direction == "rx":  # counted as the daemon's hardware layer counts them
                if msg["is_rtr"] or msg["is_error"] or msg["is_extended"] or (msg["id"] >> 5) not in nodes:
                    foreign += 1
                else:
                    try:
                        cs.decode(msg["id"], bytes(msg["data"]))
                    except ProtocolError:
                        invalid += 1
        elif topic == "/omr/events":
            events.append({"t": round(msg["t"], 6), "level": msg["level"], "event": msg["event"],
                           "detail": msg["detail"]})
            if msg["level"] == "fault":
                faults.append(msg["detail"])
    if stats is None:
        raise LogError(f"{path}: no complete message ({log.status()})")
    recorded = {}
    if SUMMARY_METADATA in log.metadata:
        recorded = json.loads(log.metadata[SUMMARY_METADATA].get("json", "{}"))
    stats.frames["invalid"] = invalid
    stats.frames["foreign"] = foreign
    # these two only the daemon could see (its bus's drops; estimates judged at its receive times)
    stats.frames["dropped"] = recorded.get("frames", {}).get("dropped", 0)
    stats.frames["inconsistent"] = recorded.get("frames", {}).get("inconsistent", 0)
    span = (last_stamp - first_stamp) if first_stamp is not None and last_stamp > first_stamp else 0.0
    rate = bitrate or recorded.get("bitrate") or _bitrate_of(log)
    exit_reason = recorded.get("exit_reason") or (f"fault: {faults[-1]}" if faults else
                                                   ("" if log.finished else "the file was not finished"))
    info = _run_info(log)
    return stats.result(
        log=str(path),
        log_dropped_batches=recorded.get("log_dropped_batches", 0),
        bus=recorded.get("bus", "?"),
        mode=info["mode"],
        state=recorded.get("state", "?"),
        exit_reason=exit_reason,
        exit_code=recorded.get("exit_code"),
        warnings=recorded.get("warnings", []),
        recovered_messages=log.recovered,
        finished=log.finished,
        file_status=log.status(),
        frames_by_id={d: {f"0x{k:03X}": v for k, v in sorted(c.items())} for d, c in by_id.items()},
        # lockstep runs faster than real time: frames per second say nothing about the bus
        bus_load=round(bits / span / rate, 4) if span and rate and info["mode"] != "lockstep" else None,
        bitrate=rate,
        events=events,
    )


def _stored_config(log: McapLog) -> config_mod.Config:
    """The log's stored config, or the defaults (a file from can.logger has none)."""
    text = log.metadata.get("omr_rt.config", {}).get("toml", "")
    try:
        return config_mod.load_string(text, "<log>") if text else config_mod.from_dict({})
    except Exception:
        return config_mod.from_dict({})


def _bitrate_of(log: McapLog) -> int:
    return _stored_config(log).can.bitrate


# -- controller re-run -----------------------------------------------------------


def config_of(log_path) -> config_mod.Config:
    """The config stored in a log (omr_rt.config metadata)."""
    log = McapLog(log_path)
    for _ in log.messages(topics=["/omr/state"]):
        break  # metadata comes first; one message is enough to have read it
    text = log.metadata.get("omr_rt.config", {}).get("toml")
    if text is None:
        raise LogError(f"{log_path}: no omr_rt.config metadata; give --config")
    return config_mod.load_string(text, f"{log_path} (stored config)")


class _NoBus:
    """OdriveAxes needs a bus only to send; a re-run sends nothing."""

    def send(self, msg):  # pragma: no cover - never called
        raise AssertionError("a re-run must not send")


def rerun(path, config: config_mod.Config | None = None) -> dict:
    """Feed the recorded encoder frames through estimation and control offline.

    For every control step of the log, the frames received before it update the
    axes exactly as in the daemon (the same :class:`OdriveAxes.handle`), then the
    odometry and the controller run, and the torques are compared with the three
    Set_Input_Torque frames that were sent. The same config gives a difference of
    zero up to float32 rounding; another config shows what it would have commanded.
    """
    info_log = McapLog(path)
    config = config or config_of(path)
    hw = OdriveAxes(_NoBus(), config.can, max_wheel_speed_rad_s=config.daemon.max_wheel_speed_rad_s,
                    encoder_period_s=min(1.0 / config.daemon.rate_hz, config.firmware_sim.encoder_period_s or 1.0))
    model = RobotModel.from_config(config.robot)
    controller_name = None
    odometry = WheelOdometry(model, config.simulation.initial_pose)
    limit = config.daemon.torque_limit_nm
    units = hw.units
    sent = []
    steps = 0
    max_diff = [0.0, 0.0, 0.0]
    controller = reference = None
    for topic, _, msg in info_log.messages():
        if controller is None:
            info = _run_info(info_log)
            controller_name = info["controller"] if info["controller"] in ("bv", "ct") else config.controller.kind
            controller = make_controller(controller_name, model, config.controller)
            lockstep = info["mode"] == "lockstep"
            name = info["trajectory"] if info["trajectory"] != "?" else config.trajectory.name
            reference = Hold(make_trajectory(config.trajectory, name), config.trajectory.duration_s)
        if topic == "/can/rx":
            # the daemon's clock: receive time in real time, the coming tick's time in lockstep
            now = steps * info["dt_s"] if lockstep else msg["timestamp"]
            hw.handle(frame_to_message(topic, msg), now)
        elif topic == "/can/tx":
            if msg["id"] & 0x1F == cs.SetInputTorque.CMD:
                sent.append((msg["id"] >> 5, cs.TORQUE_LAYOUT.unpack_from(bytes(msg["data"]))[0]))
        elif topic == "/omr/state":
            angles, speeds = hw.wheel_state()
            q, qdot = odometry.update(angles, speeds)
            out = controller.update(q, qdot, reference.sample(msg["t"]))
            tau = [max(-limit, min(limit, x)) for x in out.tau]
            recorded = {node: value for node, value in sent[-3:]}
            for i, node in enumerate(hw.node_ids):
                computed = cs.TORQUE_LAYOUT.unpack(cs.TORQUE_LAYOUT.pack(units.motor_torque(tau[i])))[0]
                if node in recorded:
                    diff = abs(units.wheel_torque(computed - recorded[node]))
                    if diff > max_diff[i] or math.isnan(diff):
                        max_diff[i] = diff
            sent = []
            steps += 1
    if steps == 0:
        raise LogError(f"{path}: no control steps to re-run ({info_log.status()})")
    return {
        "steps": steps,
        "controller": controller_name,
        "config": config.source,
        "max_torque_difference_nm": max_diff,
        "max_abs_difference_nm": max(max_diff),
        "file_status": info_log.status(),
    }


# -- onto a bus --------------------------------------------------------------------


def frames(path, direction: str = "both"):
    """The recorded frames as python-can messages, in file order."""
    topics = {"rx": ["/can/rx"], "tx": ["/can/tx"], "both": list(FRAME_TOPICS)}[direction]
    for topic, _, frame in McapLog(path).messages(topics=topics):
        yield frame_to_message(topic, frame)


def count_frames(path, direction: str = "both") -> int | None:
    """Frames in a finished file, from its summary (cheap); None for a file cut short."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:
        return None
    if summary is None or summary.statistics is None:
        return None
    topics = {"rx": {"/can/rx"}, "tx": {"/can/tx"}, "both": set(FRAME_TOPICS)}[direction]
    ids = [cid for cid, ch in summary.channels.items() if ch.topic in topics]
    return sum(summary.statistics.channel_message_counts.get(cid, 0) for cid in ids)


def to_bus(path, bus: can.BusABC, direction: str = "both", speed: float = 1.0, progress=None) -> dict:
    """Send the recorded frames with their recorded spacing (divided by ``speed``)."""
    sent = 0
    start_wall = first_stamp = None
    for msg in frames(path, direction):
        if first_stamp is None:
            first_stamp, start_wall = msg.timestamp, time.monotonic()
        due = start_wall + (msg.timestamp - first_stamp) / speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        out = can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                          is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame,
                          dlc=msg.dlc, data=msg.data)
        bus.send(out)
        sent += 1
        if progress is not None:
            progress(1)
    return {"sent": sent, "speed": speed, "direction": direction}
