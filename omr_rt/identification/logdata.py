"""A run's log as the arrays the fit needs: encoder samples and torque timelines. The I/O edge.

One streaming pass over /can/rx and /can/tx (:class:`~omr_rt.logs.reader.McapLog`):

- encoder estimates (Get_Encoder_Estimates, pos [rev] and vel [rev/s] at the
  motor) of the [can] node ids, turned into wheel angles [rad] and speeds
  [rad/s] through [can] gear_ratio;
- the commanded torques as sent (Set_Input_Torque, float32 at the motor), at the
  wheel. The boards apply them (clamped at their own limit, which the log does
  not know: keep commands below it).

Times: the boards sample at a steady period, so the samples of the first
wheel are put on a regular grid: in lockstep, j steps of [firmware_sim]
lockstep_step_s (simulated time stands still between steps); in real time,
whole [boards] encoder periods between samples, counted from the wheels' turn
(:func:`sample_clock`), since the bus stamps add a varying reception delay. Where boards report at their own moments, each
wheel's estimates are interpolated to the first wheel's stamps. A torque is in
force from the sample before it was sent (by stamp order), as firmware-sim
applies it: the step the boards take next; a board that applies it on arrival
shows as a constant delay, which the fit estimates (:mod:`.regressor`).

The stored config gives the geometry ([robot] r, L, wheel angles), the bus setup
and the start pose; never [plant], which a real robot does not have. What a fit
cannot use is refused with one line (:class:`~omr_rt.errors.IdentificationError`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import config as config_mod
from ..canbus import cansimple as cs
from ..errors import IdentificationError, OmrError
from ..logs.layout import RX_TOPIC, TX_TOPIC, RunInfo
from ..logs.reader import McapLog

_ENCODER, _TORQUE = cs.EncoderEstimates.CMD, cs.SetInputTorque.CMD
MOTION_FLOOR_RAD_S = 1e-3  # a wheel slower than this stands still


@dataclass
class RunData:
    """One log's samples. times (N,) [s] on the boards' clock, a whole number of ``period_s``
    apart, and their bus stamps (N,) [s]; wheel_angles, wheel_speeds (N, 3) [rad, rad/s]; per
    wheel, torque_times (F_i,) [s, on the boards' clock], their bus stamps, and torque_values
    (F_i,) [N m at the wheel]."""

    path: str
    config: config_mod.Config
    info: RunInfo
    lockstep: bool
    times: np.ndarray
    wheel_angles: np.ndarray
    wheel_speeds: np.ndarray
    torque_times: list
    torque_values: list
    period_s: float
    stamps: np.ndarray
    torque_stamps: list


def _stored_config(log: McapLog) -> config_mod.Config:
    text = log.config_text
    if text is None:
        raise IdentificationError(f"{log.path}: no omr_rt.config metadata: not a log of omr-rt run, "
                                  "so the robot's geometry and bus setup are unknown")
    try:
        return config_mod.load_string(text, f"{log.path} (stored config)")
    except OmrError as exc:
        raise IdentificationError(str(exc)) from exc


def read_run(path: str | Path) -> RunData:
    """The samples of one log; refuses a file that is cut short or lacks encoder or torque frames."""
    try:
        log = McapLog(path)
    except OmrError as exc:
        raise IdentificationError(str(exc)) from exc
    encoders: list[list] = [[], [], []]  # (stamp, pos_rev, vel_rev_s) per wheel
    torques: list[list] = [[], [], []]  # (stamp, motor torque)
    wheel_of = config = None
    for topic, _, msg in log.messages(topics=[RX_TOPIC, TX_TOPIC]):
        if wheel_of is None:  # the metadata precedes every message
            config = _stored_config(log)
            wheel_of = {node: i for i, node in enumerate(config.can.node_ids)}
        if msg["is_rtr"] or msg["is_error"] or msg["is_extended"]:
            continue
        node, cmd = cs.split_id(msg["id"])
        wheel = wheel_of.get(node)
        if wheel is None:
            continue
        data = bytes(msg["data"])
        if topic == RX_TOPIC and cmd == _ENCODER and len(data) >= 8:
            pos, vel = cs.ENCODER_LAYOUT.unpack_from(data)
            encoders[wheel].append((msg["timestamp"], pos, vel))
        elif topic == TX_TOPIC and cmd == _TORQUE and len(data) >= 4:
            torques[wheel].append((msg["timestamp"], cs.TORQUE_LAYOUT.unpack_from(data)[0]))
    where = f"{log.path}"
    if not log.finished:
        raise IdentificationError(f"{where}: {log.status()}; a fit needs the whole run: how it ended "
                                  "(a fault, a crash) is in the part that is missing")
    if config is None:
        raise IdentificationError(f"{where}: no CAN frames (/can/rx, /can/tx): a log of omr-rt run is needed")
    if not all(torques):
        raise IdentificationError(f"{where}: no torque frames (Set_Input_Torque in /can/tx) for wheel "
                                  f"{1 + [bool(t) for t in torques].index(False)}: the fit needs the torques sent")
    if min(len(e) for e in encoders) < 2:
        raise IdentificationError(f"{where}: no encoder estimates (Get_Encoder_Estimates in /can/rx) for "
                                  f"wheel {1 + [len(e) >= 2 for e in encoders].index(False)}")
    info = log.run_info
    lockstep = info.mode == "lockstep"
    units = cs.WheelUnits(config.can.gear_ratio)
    enc = [np.array(e, dtype=float) for e in encoders]
    stamps = enc[0][:, 0]
    if lockstep:
        period = config.firmware_sim.lockstep_step_s
        times = (np.arange(len(stamps)) + 1.0) * period  # after each step
    else:
        period = config.boards.encoder_period_s
        if not period > 0:
            raise IdentificationError(f"{where}: [boards] encoder_period_s is 0: the fit needs cyclic estimates")
    # the other wheels' estimates at the first wheel's (the same frames' batch on firmware-sim)
    angles = np.stack([units.wheel_angle(np.interp(stamps, e[:, 0], e[:, 1])) for e in enc], axis=1)
    speeds = np.stack([units.wheel_speed(np.interp(stamps, e[:, 0], e[:, 2])) for e in enc], axis=1)
    if not lockstep:
        times = sample_clock(stamps, angles, speeds, period)
    inside = (stamps >= max(e[0, 0] for e in enc)) & (stamps <= min(e[-1, 0] for e in enc))
    # a torque is in force from the sample before it was sent: the step the boards take with it
    torque_stamps = [np.array([s for s, _ in t]) for t in torques]
    torque_times = []
    for sent in torque_stamps:
        before = np.searchsorted(stamps, sent, side="right") - 1
        torque_times.append(np.where(before < 0, times[0] - 1.0, times[np.clip(before, 0, None)]))
    torque_values = [units.wheel_torque(np.array([v for _, v in t])) for t in torques]
    return RunData(str(log.path), config, info, lockstep, times[inside], angles[inside], speeds[inside],
                   torque_times, torque_values, period, stamps[inside], torque_stamps)


def sample_clock(stamps: np.ndarray, wheel_angles: np.ndarray, wheel_speeds: np.ndarray,
                 period_s: float) -> np.ndarray:
    """The times [s] at which a board sampled: a whole number of periods between samples.

    A board samples at a steady period (its own clock; firmware-sim's ticks of
    simulated time); the bus stamps add a reception delay that varies (a late
    or stalled firmware-sim tick: up to many periods). The wheels' own motion
    says how long an interval took: Delta theta = dt thetadot_mean, so the
    number of periods is round(Delta theta . w / (period |w|^2)) with w the mean
    of the interval's end speeds, where the wheels turn; where they stand
    still, the stamps' difference rounded to whole periods (at least one).
    """
    dtheta = np.diff(wheel_angles, axis=0)
    mean_speed = 0.5 * (wheel_speeds[1:] + wheel_speeds[:-1])
    speed2 = (mean_speed ** 2).sum(axis=1)
    turning = speed2 > MOTION_FLOOR_RAD_S ** 2 * 1e4  # above 0.1 rad/s: a period's turn is well resolved
    by_motion = np.round((dtheta * mean_speed).sum(axis=1) / np.where(turning, speed2, 1.0) / period_s)
    by_stamps = np.maximum(1.0, np.round(np.diff(stamps) / period_s))
    periods = np.where(turning & (by_motion >= 1), by_motion, by_stamps)
    return np.concatenate([[0.0], np.cumsum(periods)]) * period_s
