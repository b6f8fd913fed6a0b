"""The hardware component: three ODrive axes over one python-can bus.

The ``read``/``write`` roles of ros2_control's hardware interface. ``read``
drains every frame received since the last tick without blocking, keeps each
axis's newest encoder estimate with its receive time, and tracks heartbeats
and axis errors; ``write`` sends one Set_Input_Torque per axis. Start-up and
stop follow ODrive's own ROS 2 plugin: Clear_Errors, closed loop, torque mode;
zero torque and IDLE at the end.

Every frame seen or sent is handed to ``tap(direction, msg)`` (the logger).
``read`` and ``write`` run inside the real-time loop: no blocking, no logging;
they allocate only the frames themselves.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field

import can

from . import cansimple as cs
from .config import CanConfig
from .errors import BusError, ProtocolError

_ENCODER, _HEARTBEAT, _TORQUE = cs.EncoderEstimates.CMD, cs.Heartbeat.CMD, cs.SetInputTorque.CMD
_ENCODER_LAYOUT, _TORQUE_LAYOUT = cs.ENCODER_LAYOUT, cs.TORQUE_LAYOUT


@dataclass
class AxisFeedback:
    """What the host knows of one axis. Times are time.monotonic() [s]."""

    node_id: int
    wheel_angle_rad: float = 0.0
    wheel_speed_rad_s: float = 0.0
    encoder_time: float = -math.inf
    encoder_count: int = 0
    axis_state: int = cs.AxisState.UNDEFINED
    axis_error: int = 0
    heartbeat_time: float = -math.inf
    # the estimate checks: last accepted and last received (pos [rev], vel [rev/s], time)
    accepted: tuple | None = None
    received: tuple | None = None
    inconsistent: int = 0
    inconsistent_times: collections.deque = field(default_factory=lambda: collections.deque(maxlen=256))


def _fits(previous, pos: float, vel: float, now: float, min_dt: float) -> bool:
    """Could the axis have moved from ``previous`` (pos, vel, time) to ``pos``? rev at the motor.

    A bound, not a prediction: receive times only bound the time between two
    estimates from above (estimates queued behind a stall arrive together), so
    the position may move at most what the speeds allow in that time, never
    less than one board period, with 25 % and 5 mrev to spare."""
    p0, v0, t0 = previous
    dt = max(now - t0, min_dt)
    return abs(pos - p0) <= 0.005 + 0.625 * (abs(v0) + abs(vel)) * dt


class OdriveAxes:
    def __init__(self, bus: can.BusABC, cfg: CanConfig, tap=None, clock=time.monotonic,
                 max_wheel_speed_rad_s: float = math.inf, encoder_period_s: float = 0.001):
        self.bus = bus
        self.max_speed_rev_s = max_wheel_speed_rad_s * cfg.gear_ratio / (2 * math.pi)
        self.encoder_period_s = encoder_period_s
        self.cfg = cfg
        self.units = cs.WheelUnits(cfg.gear_ratio)
        self.node_ids = tuple(cfg.node_ids)
        self.axes = {n: AxisFeedback(n) for n in self.node_ids}
        self._index = {n: i for i, n in enumerate(self.node_ids)}
        self.tap = tap or (lambda direction, msg: None)
        self.clock = clock
        self.rx = self.tx = self.invalid = self.foreign = self.inconsistent = 0
        self.send_errors = 0
        pad = b"\0" * (cfg.torque_frame_bytes - 4)
        self._torque_pad = pad
        self._torque_ids = tuple(cs.arbitration_id(n, _TORQUE) for n in self.node_ids)
        self._send_batch = getattr(bus, "send_batch", None)  # localcan: one lock for a tick's frames
        self._recv_batch = getattr(bus, "recv_batch", None)  # localcan: one drain for a tick's frames

    # -- frames -------------------------------------------------------------------

    def _send(self, frame_id: int, data: bytes = b"", rtr: bool = False) -> None:
        self._send_frames([can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                                       is_remote_frame=rtr, dlc=8 if rtr else len(data))])

    def send_message(self, node_id: int, message) -> None:
        self._send(*cs.encode(node_id, message))

    def handle(self, msg: can.Message, now: float) -> None:
        """One received frame. Bad input is counted, never raised."""
        self.rx += 1
        self.tap("rx", msg)
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self.foreign += 1
            return
        node, cmd = msg.arbitration_id >> 5, msg.arbitration_id & 0x1F
        axis = self.axes.get(node)
        if axis is None:
            self.foreign += 1
            return
        data = msg.data
        if cmd == _ENCODER:
            if len(data) < 8:
                self.invalid += 1
                return
            pos, vel = _ENCODER_LAYOUT.unpack_from(data)
            if not (math.isfinite(pos) and math.isfinite(vel)) or abs(vel) > self.max_speed_rev_s:
                self.invalid += 1
                return
            # accept what continues the last accepted estimate, or the last received one (a
            # real jump after a gap); reject the rest: a corrupt frame, or a second source
            previous, axis.received = axis.received, (pos, vel, now)
            if axis.accepted is not None and not _fits(axis.accepted, pos, vel, now, self.encoder_period_s) \
                    and (previous is None or not _fits(previous, pos, vel, now, self.encoder_period_s)):
                axis.inconsistent += 1
                axis.inconsistent_times.append(now)
                self.inconsistent += 1
                return
            axis.accepted = (pos, vel, now)
            axis.wheel_angle_rad = self.units.wheel_angle(pos)
            axis.wheel_speed_rad_s = self.units.wheel_speed(vel)
            axis.encoder_time = now
            axis.encoder_count += 1
        elif cmd == _HEARTBEAT:
            try:
                hb = cs.Heartbeat.decode(bytes(data))
            except Exception:  # struct.error: too short
                self.invalid += 1
                return
            axis.axis_state, axis.axis_error, axis.heartbeat_time = hb.axis_state, hb.axis_error, now
        else:
            try:
                cs.decode(msg.arbitration_id, bytes(data))
            except ProtocolError:
                self.invalid += 1
            # other valid frames (our own commands echoed, Get_Error answers) need no action

    # -- the real-time path --------------------------------------------------------

    def read(self) -> float:
        """Drain the receive queue without blocking; returns the time of the read."""
        now = self.clock()
        if self._recv_batch is not None:
            for msg in self._recv_batch():
                self.handle(msg, now)
            return now
        recv = self.bus.recv
        while True:
            msg = recv(0.0)
            if msg is None:
                return now
            self.handle(msg, now)

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` for one frame (lockstep and start-up); True if one came."""
        msg = self.bus.recv(timeout)
        if msg is None:
            return False
        self.handle(msg, self.clock())
        return True

    def wheel_state(self):
        """(wheel angles [rad], wheel speeds [rad/s]) in wheel order 1, 2, 3."""
        axes = [self.axes[n] for n in self.node_ids]
        return (tuple(a.wheel_angle_rad for a in axes), tuple(a.wheel_speed_rad_s for a in axes))

    def write(self, wheel_torques) -> None:
        """Send one Set_Input_Torque per axis (wheel torques [N m], already limited)."""
        motor = self.units.motor_torque
        pad = self._torque_pad
        frames = [can.Message(arbitration_id=frame_id, data=_TORQUE_LAYOUT.pack(motor(torque)) + pad,
                              is_extended_id=False) for frame_id, torque in zip(self._torque_ids, wheel_torques)]
        self._send_frames(frames)

    def _send_frames(self, frames) -> None:
        try:
            if self._send_batch is not None:
                self._send_batch(frames)
            else:
                for msg in frames:
                    self.bus.send(msg)
        except can.CanError as exc:
            self.send_errors += 1
            raise BusError(f"CAN send failed: {exc}") from exc
        stamp = time.time()
        for msg in frames:
            self.tx += 1
            msg.timestamp = stamp
            self.tap("tx", msg)

    # -- lifecycle -------------------------------------------------------------------

    def request_heartbeats(self) -> None:
        for n in self.node_ids:
            self._send(cs.arbitration_id(n, _HEARTBEAT), rtr=True)

    def request_encoders(self) -> None:
        for n in self.node_ids:
            self._send(cs.arbitration_id(n, _ENCODER), rtr=True)

    def activate(self) -> None:
        for n in self.node_ids:
            self.send_message(n, cs.ClearErrors(0))
            self.send_message(n, cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH))
            self.send_message(n, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL))

    def deactivate(self) -> None:
        """Zero torque on every axis, then IDLE. Tries every frame even if some fail."""
        failures = []
        for frame_id in self._torque_ids:
            try:
                self._send(frame_id, _TORQUE_LAYOUT.pack(0.0) + self._torque_pad)
            except BusError as exc:
                failures.append(exc)
        for n in self.node_ids:
            try:
                self.send_message(n, cs.SetAxisState(cs.AxisState.IDLE))
            except BusError as exc:
                failures.append(exc)
        if failures:
            raise failures[0]

    @property
    def frames_dropped(self) -> int:
        return int(getattr(self.bus, "frames_dropped", 0))
