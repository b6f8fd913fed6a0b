"""The hardware component: three ODrive axes over one python-can bus.

The ``read``/``write`` roles of ros2_control's hardware interface. ``read``
drains every frame received since the last tick without blocking, keeps each
axis's newest encoder estimate with its receive time, and tracks heartbeats
and axis errors; ``write`` sends one Set_Input_Torque per axis. Start-up and
stop follow ODrive's own ROS 2 plugin: Clear_Errors, closed loop, torque mode;
zero torque and IDLE at the end.

The component owns its state and reports health: ``feedback`` (one
:class:`AxisFeedback` per wheel, updated here, only read elsewhere),
``missing_heartbeats()``, ``armed()``, ``encoder_counts()`` and the frame
counters. An estimate is judged against the axis's motion at its bus
timestamp where the bus gives one (so a log's replay judges it the same way),
else at the time it was read.

Every frame seen or sent is handed to ``tap(direction, records, stamp)`` (the
logger), one call per read or write: received frames (direction 0) as records
of :mod:`omr_rt.canbus.frames` with ``stamp`` None; sent ones (direction 1) as
``(arbitration_id, flags, dlc, data)`` with their common send ``stamp`` [s].
``read`` and ``write`` run inside the real-time loop: no blocking, no
logging; they allocate only the frame records. On a bus with ``recv_records`` and
``send_records`` (``localcan``) no ``can.Message`` is built at all.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field

import can

from ..canbus import cansimple as cs
from ..canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_RTR, from_message, to_message
from ..config import CanConfig, Config
from ..errors import BusError, ProtocolError

RX, TX = 0, 1
INCONSISTENT_KEPT = 256  # times of rejected estimates kept per axis
_FOREIGN = FLAG_ERROR | FLAG_RTR | FLAG_EXTENDED | FLAG_FD  # ODrive boards send classical frames only
_TWO_PI = cs.TWO_PI

_ENCODER, _HEARTBEAT, _TORQUE = cs.EncoderEstimates.CMD, cs.Heartbeat.CMD, cs.SetInputTorque.CMD
_ENCODER_LAYOUT, _TORQUE_LAYOUT = cs.ENCODER_LAYOUT, cs.TORQUE_LAYOUT


@dataclass
class AxisFeedback:
    """What the host knows of one axis. Times are time.monotonic() [s]."""

    node_id: int
    wheel_angle_rad: float = 0.0
    wheel_speed_rad_s: float = 0.0
    encoder_time: float = -math.inf
    encoder_count: int = 0  # estimates accepted so far
    axis_state: int = cs.AxisState.UNDEFINED
    axis_error: int = 0
    heartbeat_time: float = -math.inf
    # the estimate checks: last accepted and last received (pos [rev], vel [rev/s], time)
    accepted: tuple | None = None
    received: tuple | None = None
    inconsistent: int = 0
    inconsistent_times: collections.deque = field(default_factory=lambda: collections.deque(maxlen=INCONSISTENT_KEPT))

    def inconsistent_burst(self, count: int, window_s: float, now: float) -> bool:
        """More than ``count`` estimates rejected as not fitting the motion within the last
        ``window_s`` (``count`` < :data:`INCONSISTENT_KEPT`). Real-time safe: O(1)."""
        times = self.inconsistent_times
        return len(times) > count and now - times[-1 - count] < window_s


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
                 max_wheel_speed_rad_s: float = math.inf, encoder_period_s: float = 0.001,
                 judge_at_bus_time: bool = True):
        self.bus = bus
        self.max_speed_rev_s = max_wheel_speed_rad_s * cfg.gear_ratio / (2 * math.pi)
        self.encoder_period_s = encoder_period_s
        self.cfg = cfg
        self.units = cs.WheelUnits(cfg.gear_ratio)
        self.node_ids = tuple(cfg.node_ids)
        self.axes = {n: AxisFeedback(n) for n in self.node_ids}
        self.feedback = tuple(self.axes[n] for n in self.node_ids)  # in wheel order 1, 2, 3
        self.tap = tap or (lambda direction, records, stamp: None)
        self.clock = clock
        self.judge_at_bus_time = judge_at_bus_time
        self.rx = self.tx = self.invalid = self.foreign = self.inconsistent = 0
        self.send_errors = 0
        pad = b"\0" * (cfg.torque_frame_bytes - 4)
        self._torque_pad = pad
        self._torque_ids = tuple(cs.arbitration_id(n, _TORQUE) for n in self.node_ids)
        self._send_records = getattr(bus, "send_records", None)  # localcan: no can.Message on the hot path
        self._recv_records = getattr(bus, "recv_records", None)

    @classmethod
    def from_config(cls, bus, config: Config, tap=None, clock=time.monotonic, lockstep: bool = False,
                    bus_is_log: bool = False) -> "OdriveAxes":
        """The component as the daemon runs it (and replay re-runs it): limits from [daemon],
        the boards' encoder period from [boards]. In lockstep an estimate is judged at the
        simulated time of its tick (``clock``), since wall-clock spacing means nothing there."""
        period = 1.0 / config.daemon.rate_hz
        return cls(bus, config.can, tap=tap, clock=clock, max_wheel_speed_rad_s=config.daemon.max_wheel_speed_rad_s,
                   encoder_period_s=min(period, config.boards.encoder_period_s or 1.0),
                   judge_at_bus_time=not lockstep)

    @property
    def uses_records(self) -> bool:
        """True when the bus moves frame records (localcan): no can.Message on the loop's path."""
        return self._recv_records is not None

    # -- frames -------------------------------------------------------------------

    def _send(self, frame_id: int, data: bytes = b"", rtr: bool = False) -> None:
        self._send_frames([(frame_id, FLAG_RTR if rtr else 0, 8 if rtr else len(data), data)])

    def send_message(self, node_id: int, message) -> None:
        self._send(*cs.encode(node_id, message))

    def handle(self, msg: can.Message, now: float) -> None:
        """One received python-can message (``now``: receive time [s]). Bad input is counted, never raised."""
        record = from_message(msg)
        self.tap(RX, [record], None)
        self.handle_record(record, now)

    def handle_record(self, record: tuple, now: float) -> None:
        """One received frame record (:mod:`omr_rt.canbus.frames`), read at ``now``; :meth:`read`
        taps a tick's records at once, replay feeds a log's. Bad input is counted, never raised."""
        self.rx += 1
        stamp, arbitration_id, flags, _, data = record
        if flags & _FOREIGN:
            self.foreign += 1
            return
        axis = self.axes.get(arbitration_id >> 5)
        if axis is None:
            self.foreign += 1
            return
        cmd = arbitration_id & 0x1F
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
            at = stamp if self.judge_at_bus_time and stamp > 0 else now
            previous, axis.received = axis.received, (pos, vel, at)
            accepted = axis.accepted
            if accepted is not None and not _fits(accepted, pos, vel, at, self.encoder_period_s) \
                    and (previous is None or not _fits(previous, pos, vel, at, self.encoder_period_s)):
                axis.inconsistent += 1
                axis.inconsistent_times.append(now)
                self.inconsistent += 1
                return
            axis.accepted = axis.received
            gear = self.cfg.gear_ratio  # as WheelUnits: rev at the motor -> rad at the wheel
            axis.wheel_angle_rad = pos * _TWO_PI / gear
            axis.wheel_speed_rad_s = vel * _TWO_PI / gear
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
                cs.decode(arbitration_id, bytes(data))
            except ProtocolError:
                self.invalid += 1
            # other valid frames (our own commands echoed, Get_Error answers) need no action

    # -- the real-time path --------------------------------------------------------

    def read(self) -> float:
        """Drain the receive queue without blocking; returns the time of the read."""
        now = self.clock()
        if self._recv_records is not None:
            records = self._recv_records()
        else:
            records, recv = [], self.bus.recv
            while (msg := recv(0.0)) is not None:
                records.append(from_message(msg))
        if records:
            self.tap(RX, records, None)
            handle = self.handle_record
            for record in records:
                handle(record, now)
        return now

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` for one frame (lockstep and start-up); True if one came."""
        msg = self.bus.recv(timeout)
        if msg is None:
            return False
        self.handle(msg, self.clock())
        return True

    def wheel_state(self):
        """(wheel angles [rad], wheel speeds [rad/s]) in wheel order 1, 2, 3."""
        a, b, c = self.feedback
        return ((a.wheel_angle_rad, b.wheel_angle_rad, c.wheel_angle_rad),
                (a.wheel_speed_rad_s, b.wheel_speed_rad_s, c.wheel_speed_rad_s))

    def write(self, wheel_torques) -> None:
        """Send one Set_Input_Torque per axis (wheel torques [N m], already limited)."""
        gear, pad, pack = self.cfg.gear_ratio, self._torque_pad, _TORQUE_LAYOUT.pack
        size = 4 + len(pad)
        self._send_frames([(frame_id, 0, size, pack(torque / gear) + pad)
                           for frame_id, torque in zip(self._torque_ids, wheel_torques)])

    def _send_frames(self, records) -> None:
        """Send ``(arbitration_id, flags, dlc, data)`` records in order and tap them."""
        try:
            if self._send_records is not None:
                stamp = self._send_records(records)
            else:
                for arbitration_id, flags, dlc, data in records:
                    self.bus.send(to_message((0.0, arbitration_id, flags, dlc, data), is_rx=False))
                stamp = time.time()
        except can.CanError as exc:
            self.send_errors += 1
            raise BusError(f"CAN send failed: {exc}") from exc
        self.tx += len(records)
        self.tap(TX, records, stamp)

    # -- health ------------------------------------------------------------------------

    def encoder_counts(self) -> tuple[int, ...]:
        """Estimates accepted so far, per axis in wheel order. Real-time safe."""
        a, b, c = self.feedback
        return (a.encoder_count, b.encoder_count, c.encoder_count)

    def missing_heartbeats(self) -> list[int]:
        """Nodes never heard from."""
        return [a.node_id for a in self.feedback if a.heartbeat_time == -math.inf]

    def armed(self) -> bool:
        """Every axis in closed loop with no error."""
        return all(a.axis_state == cs.AxisState.CLOSED_LOOP_CONTROL and not a.axis_error for a in self.feedback)

    def axis_states(self) -> dict[int, tuple[int, str]]:
        """(axis state, axis error in hex) per node, for a message."""
        return {a.node_id: (a.axis_state, hex(a.axis_error)) for a in self.feedback}

    def encoders_fresh(self, now: float, max_age_s: float) -> bool:
        return all(now - a.encoder_time < max_age_s for a in self.feedback)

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
