"""The log's layout in one place: topics, schemas, metadata names and the records.

Everything that writes or reads an omr-rt MCAP file takes its names from
here (after the mcap library's ``well_known.py`` and ``records.py``).

Channels (the JSON encoding: message encoding ``json``, a ``jsonschema`` schema
each, one message per frame; :mod:`omr_rt.logs.cdr` has the same channels in
ROS 2 CDR, a tick's frames in one message. Foxglove decodes either with no code
of this project, ``mcap cat --json`` the JSON):

  /omr/state    per control step: t, q, qdot, q_d, qdot_d, qddot_d, tau, tau_ct, tau_lv, f, a
  /can/rx       every frame received, fields as ROS 2 can_msgs/msg/Frame plus the bus timestamp
  /can/tx       every frame sent
  /omr/timing   per tick: tick, wake_latency_us, compute_us, missed, data_age_us
  /omr/events   lifecycle and faults: t, level, event, detail
  /omr/commands every request to the command socket: t, source, command, answer
  /omr/boards   per board at [boards] telemetry_rate_hz: t, node, bus V and A, FET and motor temperature,
                Iq setpoint and measured, torque target and estimate, powers, active errors, disarm reason

Times: ``log_time`` is integer nanoseconds (simulated time for offline runs,
CLOCK_REALTIME for the daemon); inside messages, ``t`` is seconds since the
start of the run.

Records are what the daemon's loop hands its logger process: plain tuples
tagged with their kind (a named type pickles several times slower), built by
the functions below and read back as the named types by :func:`decode`.
"""

from __future__ import annotations

import json
from typing import NamedTuple

from ..canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_RTR
from ..canbus.odrive_enums import error_names
from ..metrics.record import STATE_FIELDS

# -- topics and metadata names ------------------------------------------------------

STATE_TOPIC = "/omr/state"
RX_TOPIC = "/can/rx"
TX_TOPIC = "/can/tx"
TIMING_TOPIC = "/omr/timing"
EVENTS_TOPIC = "/omr/events"
COMMANDS_TOPIC = "/omr/commands"
BOARDS_TOPIC = "/omr/boards"
FRAME_TOPICS = (RX_TOPIC, TX_TOPIC)

CONFIG_METADATA = "omr_rt.config"  # source, toml: the effective config
RUN_METADATA = "omr_rt.run"  # controller, trajectory, dt_s, bounds, mode: how to read the state channel
SUMMARY_METADATA = "omr_rt.summary"  # json: the run's summary, written at its end
SOURCE_METADATA = "omr_rt.source"  # writer: a file written by python-can's tools
FRAME_COUNTS_METADATA = "omr_rt.frame_counts"  # /can/rx, /can/tx: frames per channel, written at the end
EVENT_LEVELS = ("info", "warning", "fault")

# -- schemas ---------------------------------------------------------------------------

_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}

STATE_SCHEMA = {
    "title": "omr_rt.State",
    "description": "One control step. SI units: m, rad, m/s, rad/s, N m (wheel torques).",
    "type": "object",
    "properties": {"t": {"type": "number", "description": "time since start [s]"},
                   **{name: _VEC3 for name in STATE_FIELDS}},
}
FRAME_SCHEMA = {
    "title": "omr_rt.CanFrame",
    "description": "A classical CAN frame, field names as ROS 2 can_msgs/msg/Frame.",
    "type": "object",
    "properties": {
        "timestamp": {"type": "number", "description": "bus timestamp [s] (kernel or localcan)"},
        "id": {"type": "integer"},
        "is_rtr": {"type": "boolean"},
        "is_extended": {"type": "boolean"},
        "is_error": {"type": "boolean"},
        "dlc": {"type": "integer"},
        "data": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 255}},
    },
}
TIMING_SCHEMA = {
    "title": "omr_rt.Timing",
    "type": "object",
    "properties": {
        "tick": {"type": "integer"},
        "wake_latency_us": {"type": "number", "description": "wake-up lateness after the deadline"},
        "compute_us": {"type": "number", "description": "read + update + write"},
        "missed": {"type": "integer", "description": "ticks skipped before this one"},
        "data_age_us": {"type": "number", "description": "age of the oldest estimate used, when the torques went out"},
    },
}
EVENT_SCHEMA = {
    "title": "omr_rt.Event",
    "type": "object",
    "properties": {
        "t": {"type": "number"},
        "level": {"type": "string", "enum": list(EVENT_LEVELS)},
        "event": {"type": "string"},
        "detail": {"type": "string"},
    },
}
COMMAND_SCHEMA = {
    "title": "omr_rt.Command",
    "description": "A request to the command socket and the daemon's answer, both as the JSON on the wire.",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "time since the daemon started [s]"},
        "source": {"type": "string", "description": "the request's source, and the client's pid and uid"},
        "command": {"type": "string"},
        "answer": {"type": "string"},
    },
}
# one board's telemetry: the fields of omr_rt.boards.telemetry (NaN until the board reported them)
BOARD_FIELDS = (("bus_voltage_v", "DC bus voltage [V]"), ("bus_current_a", "the board's bus current [A]"),
                ("fet_temperature_c", "inverter (FET) temperature [deg C]"),
                ("motor_temperature_c", "motor thermistor [deg C]"), ("iq_setpoint_a", "Iq setpoint [A]"),
                ("iq_measured_a", "Iq measured [A]"),
                ("torque_target_nm", "the board's torque target, after its limits [N m at the motor]"),
                ("torque_estimate_nm", "the board's estimate of the delivered torque [N m at the motor]"),
                ("electrical_power_w", "electrical power into the motor [W]"),
                ("mechanical_power_w", "mechanical power out of the motor [W]"))
BOARDS_SCHEMA = {
    "title": "omr_rt.Board",
    "description": "One motor board's telemetry (ODrive Get_* messages); numbers are null until reported.",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "time since the daemon started [s]"},
        "node": {"type": "integer"},
        **{name: {"type": ["number", "null"], "description": text} for name, text in BOARD_FIELDS},
        "active_errors": {"type": "integer", "description": "ODrive.Error bits; -1 until reported"},
        "disarm_reason": {"type": "integer", "description": "ODrive.Error bits; -1 until reported"},
        "errors": {"type": "string", "description": "active errors by name"},
        "disarm": {"type": "string", "description": "disarm reason by name"},
    },
}
CHANNELS = {STATE_TOPIC: STATE_SCHEMA, RX_TOPIC: FRAME_SCHEMA, TX_TOPIC: FRAME_SCHEMA,
            TIMING_TOPIC: TIMING_SCHEMA, EVENTS_TOPIC: EVENT_SCHEMA, COMMANDS_TOPIC: COMMAND_SCHEMA,
            BOARDS_TOPIC: BOARDS_SCHEMA}

# -- messages (what the channels hold) ----------------------------------------------------


def frame_message(timestamp: float, arbitration_id: int, data: bytes, is_rtr=False, is_extended=False,
                  is_error=False, dlc=None) -> dict:
    return {"timestamp": timestamp, "id": arbitration_id, "is_rtr": is_rtr, "is_extended": is_extended,
            "is_error": is_error, "dlc": len(data) if dlc is None else dlc, "data": list(data)}


def frame_messages(frames, common_stamp: float | None = None):
    """(log time [ns], frame message) of each of a tick's frame records: received ones
    (timestamp, id, flags, dlc, data), or sent ones (id, flags, dlc, data) sent at ``common_stamp`` [s]."""
    for frame in frames:
        stamp, (ident, flags, dlc, data) = (frame[0], frame[1:]) if common_stamp is None else (common_stamp, frame)
        yield int(stamp * 1e9), frame_message(stamp, ident, data, bool(flags & FLAG_RTR), bool(flags & FLAG_EXTENDED),
                                              bool(flags & FLAG_ERROR), dlc)


def frame_record(message: dict) -> tuple:
    """A frame message read back as a frame record of :mod:`omr_rt.canbus.frames`."""
    flags = (FLAG_EXTENDED if message["is_extended"] else 0) | (FLAG_RTR if message["is_rtr"] else 0) \
        | (FLAG_ERROR if message["is_error"] else 0)
    return (message["timestamp"], message["id"], flags, message["dlc"],
            b"" if message["is_rtr"] else bytes(message["data"]))


def state_message(t: float, q, qdot, q_d, qdot_d, qddot_d, tau, tau_ct, tau_lv, f, a) -> dict:
    return {"t": t, "q": list(q), "qdot": list(qdot), "q_d": list(q_d), "qdot_d": list(qdot_d),
            "qddot_d": list(qddot_d),
            "tau": list(tau), "tau_ct": list(tau_ct), "tau_lv": list(tau_lv), "f": list(f), "a": list(a)}


def run_metadata(controller: str, trajectory: str, dt_s: float, lower, upper, mode: str) -> dict[str, str]:
    """The ``omr_rt.run`` metadata record: what a reader needs to interpret the state channel."""
    return {"controller": controller, "trajectory": trajectory, "dt_s": repr(dt_s),
            "lower_bounds": json.dumps(list(lower)), "upper_bounds": json.dumps(list(upper)), "mode": mode}


class RunInfo(NamedTuple):
    """``omr_rt.run`` read back; "?" and zeros where a file (from can.logger, say) has none."""

    controller: str
    trajectory: str
    dt_s: float
    lower_bounds: tuple
    upper_bounds: tuple
    mode: str


def parse_run_metadata(metadata: dict) -> RunInfo:
    info = metadata.get(RUN_METADATA, {})
    return RunInfo(info.get("controller", "?"), info.get("trajectory", "?"), float(info.get("dt_s") or 0.001),
                   tuple(json.loads(info.get("lower_bounds", "[0, 0, 0]"))),
                   tuple(json.loads(info.get("upper_bounds", "[0, 0, 0]"))), info.get("mode", "?"))


# -- records: the loop -> logger hand-over ------------------------------------------------

FRAMES_RECEIVED, FRAMES_SENT, STATE, TIMING, EVENT, METADATA, COMMAND, BOARD = range(8)


class FramesReceived(NamedTuple):
    frames: list  # [(timestamp_s, arbitration_id, flags, dlc, data)], each with its bus timestamp


class FramesSent(NamedTuple):
    frames: list  # [(arbitration_id, flags, dlc, data)]
    stamp: float  # their common send time [s]


class StateRecord(NamedTuple):
    wall_ns: int
    t: float
    q: tuple
    qdot: tuple
    q_d: tuple
    qdot_d: tuple
    qddot_d: tuple
    tau: tuple
    tau_ct: tuple
    tau_lv: tuple
    f: tuple
    a: tuple


class TimingRecord(NamedTuple):
    wall_ns: int
    tick: int
    wake_latency_us: float
    compute_us: float
    missed: int
    data_age_us: float


class EventRecord(NamedTuple):
    wall_ns: int
    t: float
    level: str
    event: str
    detail: str


class MetadataRecord(NamedTuple):
    name: str
    data: dict


class CommandRecord(NamedTuple):
    t: float
    entry: bytes  # the command server's JSON: wall_ns, source, command, answer


class BoardRecord(NamedTuple):
    wall_ns: int
    t: float
    node: int
    values: tuple  # BOARD_FIELDS' numbers, then active_errors and disarm_reason


RECORD_TYPES = (FramesReceived, FramesSent, StateRecord, TimingRecord, EventRecord, MetadataRecord, CommandRecord,
                BoardRecord)


def frames_received(frames: list) -> tuple:
    return (FRAMES_RECEIVED, frames)


def frames_sent(frames: list, stamp: float) -> tuple:
    return (FRAMES_SENT, frames, stamp)


def state_record(wall_ns: int, t: float, q, qdot, q_d, qdot_d, qddot_d, tau, tau_ct, tau_lv, f, a) -> tuple:
    return (STATE, wall_ns, t, q, qdot, q_d, qdot_d, qddot_d, tau, tau_ct, tau_lv, f, a)


def timing_record(wall_ns: int, tick: int, wake_latency_us: float, compute_us: float, missed: int,
                  data_age_us: float) -> tuple:
    return (TIMING, wall_ns, tick, wake_latency_us, compute_us, missed, data_age_us)


def event_record(wall_ns: int, t: float, level: str, event: str, detail: str) -> tuple:
    return (EVENT, wall_ns, t, level, event, detail)


def metadata_record(name: str, data: dict) -> tuple:
    return (METADATA, name, data)


def command_record(t: float, entry: bytes) -> tuple:
    return (COMMAND, t, entry)


def board_record(wall_ns: int, t: float, node: int, values: tuple) -> tuple:
    return (BOARD, wall_ns, t, node, values)


def board_message(t: float, node: int, values: tuple) -> dict:
    """A board's record as its /omr/boards message (NaN as null: JSON has no NaN)."""
    numbers = {name: (None if v != v else v) for (name, _), v in zip(BOARD_FIELDS, values)}
    active, disarm = values[len(BOARD_FIELDS)], values[len(BOARD_FIELDS) + 1]
    return {"t": t, "node": node, **numbers, "active_errors": active, "disarm_reason": disarm,
            "errors": error_names(active) if active >= 0 else "", "disarm": error_names(disarm) if disarm >= 0 else ""}


def decode(record: tuple):
    """A handed-over tuple as its named type."""
    return RECORD_TYPES[record[0]]._make(record[1:])
