"""``omr-rt replay --rerun``: a log's recorded frames through estimation and control again.

For every control step of the log, the frames received before it update the
axes exactly as in the daemon (the same hardware component, on the same
clock: :class:`~omr_rt.analysis.replay.LogFeed`), then the same
:class:`~omr_rt.control.step.ControlStep` runs on the reference the daemon
followed (q_d, qdot_d, qddot_d from the log: a controlled stop or a command
shaped it online), and its torques are compared with the three
Set_Input_Torque frames that were sent. The log's own config gives a
difference of zero up to float32 rounding; another config shows what it
would have commanded on the same data.
"""

from __future__ import annotations

import math

from .. import config as config_mod
from ..canbus import cansimple as cs
from ..config.schema import CONTROLLER_KINDS
from ..control.controllers import make_controller
from ..control.estimation import WheelOdometry
from ..control.model import RobotModel
from ..control.step import ControlStep
from ..control.trajectories import Hold, Reference, make_trajectory
from ..errors import LogError
from ..logs.layout import RX_TOPIC, STATE_TOPIC, TX_TOPIC
from ..logs.reader import McapLog
from .replay import LogFeed, stored_config


def rerun(path, config: config_mod.Config | None = None) -> dict:
    log = McapLog(path)
    feed = step = reference = None
    sent: list = []
    max_diff = [0.0, 0.0, 0.0]
    units = cs.wheel_units(1.0, (1, 1, 1))
    for topic, _, msg in log.messages():
        if feed is None:  # the metadata precedes every message
            config = config or stored_config(log, required=True)
            info = log.run_info
            kind = info.controller if info.controller in CONTROLLER_KINDS else config.controller.kind
            name = info.trajectory if info.trajectory != "?" else config.trajectory.name
            model = RobotModel.from_config(config.robot)
            step = ControlStep(WheelOdometry(model, config.simulation.initial_pose),
                               make_controller(kind, model, config.controller), config.daemon.torque_limit_nm)
            reference = Hold(make_trajectory(config.trajectory, name, config.controller), config.trajectory.duration_s)
            feed = LogFeed(log, config)
            units = feed.hw.units
        if topic == RX_TOPIC:
            feed.received(msg)
        elif topic == TX_TOPIC:
            if msg["id"] & 0x1F == cs.SetInputTorque.CMD:
                sent.append((msg["id"] >> 5, cs.TORQUE_LAYOUT.unpack_from(bytes(msg["data"]))[0]))
        elif topic == STATE_TOPIC:
            angles, speeds = feed.hw.wheel_state()
            if "qddot_d" in msg:
                ref = Reference(tuple(msg["q_d"]), tuple(msg["qdot_d"]), tuple(msg["qddot_d"]))
            else:  # a log from before the reference was logged whole
                ref = reference.sample(msg["t"])
            result = step(msg["t"], angles, speeds, ref)
            recorded = dict(sent[-3:])
            for i, node in enumerate(feed.hw.node_ids):
                # as it went on the wire: float32 motor torque
                computed = cs.TORQUE_LAYOUT.unpack(cs.TORQUE_LAYOUT.pack(units[i].motor_torque(result.tau[i])))[0]
                if node in recorded:
                    diff = abs(units[i].wheel_torque(computed - recorded[node]))
                    if diff > max_diff[i] or math.isnan(diff):
                        max_diff[i] = diff
            sent = []
            feed.steps += 1
    if feed is None or feed.steps == 0:
        raise LogError(f"{path}: no control steps to re-run ({log.status()})")
    return {
        "steps": feed.steps,
        "controller": step.controller.name,
        "config": config.source,
        "max_torque_difference_nm": max_diff,
        "max_abs_difference_nm": max(max_diff),
        "file_status": log.status(),
    }
