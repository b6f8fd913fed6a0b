"""A run's log as the arrays the fit needs: encoder samples and torque timelines. The I/O edge.

One streaming pass over /can/rx, /can/tx and /omr/timing
(:class:`~omr_rt.logs.reader.McapLog`):

- encoder estimates (Get_Encoder_Estimates, pos [rev] and vel [rev/s] at the
  motor) of the [can] node ids, turned into wheel angles [rad] and speeds
  [rad/s] through [can] gear_ratio;
- the commanded torques as sent (Set_Input_Torque, float32 at the motor), at the
  wheel. The boards apply them (clamped at their own limit, which the log does
  not know: keep commands below it).

Times: the boards sample at a steady period, so the samples (the first
wheel's; the others' estimates are interpolated to its stamps, where boards
report at their own moments) are put a whole number of periods apart. In
lockstep, whose stamps are wall time while simulated time stands still between
steps, by the control tick that read them (:func:`lockstep_clock`); in real
time, by counting [boards] encoder periods (:func:`sample_clock`), since the
bus stamps add a varying reception delay. A torque is in force, in lockstep,
from the sample before it was sent (by stamp order): the step the boards take
next; in real time from its arrival, as a board (and firmware-sim) applies it:
the time of the sample before it plus the torque's stamp's lead on that
sample's tick, on the bus stamps' clock (:func:`tick_stamps`: the stamps'
lower edge, since a stalled sender's stamps come late). A constant delay beyond
that is what the fit's delay column estimates (:mod:`.regressor`).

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
from ..logs.layout import RX_TOPIC, TIMING_TOPIC, TX_TOPIC, RunInfo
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
    ticks: list[int] = []  # of the control loop's timing records, in file order
    ticks_before: list[int] = []  # per estimate of the first wheel: how many timing records preceded it
    wheel_of = config = None
    for topic, _, msg in log.messages(topics=[RX_TOPIC, TX_TOPIC, TIMING_TOPIC]):
        if wheel_of is None:  # the metadata precedes every message
            config = _stored_config(log)
            wheel_of = {node: i for i, node in enumerate(config.can.node_ids)}
        if topic == TIMING_TOPIC:
            ticks.append(msg["tick"])
            continue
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
            if wheel == 0:
                ticks_before.append(len(ticks))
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
    units = cs.wheel_units(config.can.gear_ratio, config.can.wheel_directions)
    enc = [np.array(e, dtype=float) for e in encoders]
    stamps = enc[0][:, 0]
    period = config.firmware_sim.lockstep_step_s if lockstep else config.boards.encoder_period_s
    if not period > 0:
        raise IdentificationError(f"{where}: [boards] encoder_period_s is 0: the fit needs cyclic estimates")
    # the other wheels' estimates at the first wheel's (the same frames' batch on firmware-sim)
    angles = np.stack([u.wheel_angle(np.interp(stamps, e[:, 0], e[:, 1])) for u, e in zip(units, enc)], axis=1)
    speeds = np.stack([u.wheel_speed(np.interp(stamps, e[:, 0], e[:, 2])) for u, e in zip(units, enc)], axis=1)
    if lockstep:
        times = lockstep_clock(np.array(ticks_before), np.array(ticks), period)
    else:
        times = sample_clock(stamps, angles, speeds, period)
    inside = (stamps >= max(e[0, 0] for e in enc)) & (stamps <= min(e[-1, 0] for e in enc)) & np.isfinite(times)
    if inside.sum() < 2:
        raise IdentificationError(f"{where}: no control loop ran (no /omr/timing records with estimates)")
    stamps, times, angles, speeds = stamps[inside], times[inside], angles[inside], speeds[inside]
    # when a torque is in force on the boards' time line: in lockstep from the sample before it was
    # sent (the step the boards take with it); in real time from its arrival, as a board's current
    # loop applies it: the sample before it plus its stamp's lead on that sample's (at most a period)
    torque_stamps = [np.array([s for s, _ in t]) for t in torques]
    torque_times = []
    ticks_at = stamps if lockstep else tick_stamps(stamps, times)
    for sent in torque_stamps:
        before = np.clip(np.searchsorted(ticks_at, sent, side="right") - 1, 0, None)
        arrived = 0.0 if lockstep else np.clip(sent - ticks_at[before], 0.0, period)
        torque_times.append(np.where(sent < ticks_at[0], times[0] - 1.0, times[before] + arrived))
    torque_values = [u.wheel_torque(np.array([v for _, v in t])) for u, t in zip(units, torques)]
    return RunData(str(log.path), config, info, lockstep, times, angles, speeds, torque_times, torque_values,
                   period, stamps, torque_stamps)


TICK_WINDOW = 101  # samples (0.1 s at 1 kHz) over which tick_stamps takes the stamps' lower edge


def tick_stamps(stamps: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Real time: the moments the boards sampled, on the bus stamps' clock [s] (N,). A sample
    reaches the bus its board's tick after, by a delay that is never negative: tens of
    microseconds mostly, milliseconds where the sender stalled. So the ticks lie on the lower edge
    of the stamps against the boards' time ``times``: per sample, the 5th percentile of stamp minus
    time over the :data:`TICK_WINDOW` samples around it. Local, so that the boards' drift against
    the host's clock, and a stretch where ``times`` miscounted the periods (a stall at a standstill),
    move the edge only where they are."""
    lag = stamps - times
    half = TICK_WINDOW // 2
    if len(lag) <= TICK_WINDOW:
        return times + np.percentile(lag, 5)
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(lag, half, mode="reflect"), TICK_WINDOW)
    return times + np.percentile(windows, 5, axis=1)


def lockstep_clock(ticks_before: np.ndarray, ticks: np.ndarray, step_s: float) -> np.ndarray:
    """Lockstep: sample k is at the simulated time of the control tick that read it [s], NaN for
    samples outside the control loop (arming, stopping).

    A tick's records are logged together: the estimates it read, the torques it sent, its timing
    record (``tick``); a logger that fell behind drops a tick's records whole, and the tick numbers
    show the gap. The estimate read by tick n is the last before n's timing record.
    """
    times = np.full(len(ticks_before), np.nan)
    last = np.append(ticks_before[1:] > ticks_before[:-1], True)  # the last estimate before a record
    valid = last & (ticks_before < len(ticks))
    times[valid] = ticks[ticks_before[valid]] * step_s
    return times


def sample_clock(stamps: np.ndarray, wheel_angles: np.ndarray, wheel_speeds: np.ndarray,
                 period_s: float) -> np.ndarray:
    """Real time: the times [s] at which a board sampled, a whole number of periods apart.

    A board samples at a steady period (its own clock; firmware-sim's ticks); the
    bus stamps add a reception delay that varies (a late or stalled firmware-sim
    tick: up to many periods). The wheels' own motion says how long an interval
    took: Delta theta = dt thetadot_mean, so the number of periods is
    Delta theta . w / (period |w|^2), w the mean of the interval's end speeds,
    where the wheels turn and that count is within 0.2 of a whole number (an
    encoder's coarse counts make it not); elsewhere, the stamps' difference
    rounded to whole periods (at least one). Counting catches the samples a
    log lacks, too.
    """
    dtheta = np.diff(wheel_angles, axis=0)
    mean_speed = 0.5 * (wheel_speeds[1:] + wheel_speeds[:-1])
    speed2 = (mean_speed ** 2).sum(axis=1)
    turning = speed2 > (100 * MOTION_FLOOR_RAD_S) ** 2
    by_motion = (dtheta * mean_speed).sum(axis=1) / np.where(turning, speed2, 1.0) / period_s
    counted = np.round(by_motion)
    # a whole number of periods, unless the position is too coarse (an encoder's counts) to say
    trusted = turning & (counted >= 1) & (np.abs(by_motion - counted) < 0.2)
    by_stamps = np.maximum(1.0, np.round(np.diff(stamps) / period_s))
    periods = np.where(trusted, counted, by_stamps)
    return np.concatenate([[0.0], np.cumsum(periods)]) * period_s
