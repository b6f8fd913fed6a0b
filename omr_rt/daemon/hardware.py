"""The hardware component: three ODrive axes over one python-can bus.

The ``read``/``write`` roles of ros2_control's hardware interface. ``read``
drains every frame received since the last tick without blocking, keeps each
axis's newest encoder estimate with its receive time, and tracks heartbeats
and axis errors; ``write`` sends one Set_Input_Torque per axis. Start-up and
stop follow ODrive's own ROS 2 plugin: Clear_Errors, closed loop, torque mode;
zero torque and IDLE at the end.

Positions, speeds and torques turn sign for a motor mounted the other way
round (``[can] wheel_directions``). Every other frame a board sends
(telemetry, Get_Error, Get_Version, TxSdo answers) goes into ``reports``
(:class:`~omr_rt.boards.telemetry.BoardReports`); ``request`` asks one node
for one message by RTR.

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

import math
import time

import can

from ..boards.telemetry import BoardReports
from ..canbus import cansimple as cs
from ..canbus.odrive_enums import axis_state_name, describe_error
from ..canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_RTR, from_message, to_message
from ..config import CanConfig, Config
from ..errors import BusError, ProtocolError
from .feedback import AxisFeedback, fits

RX, TX = 0, 1
_FOREIGN = FLAG_ERROR | FLAG_RTR | FLAG_EXTENDED | FLAG_FD  # ODrive boards send classical frames only
_TWO_PI = cs.TWO_PI

_ENCODER, _HEARTBEAT, _TORQUE = cs.EncoderEstimates.CMD, cs.Heartbeat.CMD, cs.SetInputTorque.CMD
_ENCODER_LAYOUT, _TORQUE_LAYOUT = cs.ENCODER_LAYOUT, cs.TORQUE_LAYOUT


def _record(node_id: int, message) -> tuple:
    """The frame record of a CANSimple message to ``node_id``."""
    frame_id, data = cs.encode(node_id, message)
    return (frame_id, 0, len(data), data)


class OdriveAxes:
    def __init__(self, bus: can.BusABC, cfg: CanConfig, tap=None, clock=time.monotonic,
                 max_wheel_speed_rad_s: float = math.inf, encoder_period_s: float = 0.001,
                 judge_at_bus_time: bool = True, send_retries: int = 2):
        self.bus = bus
        self.max_speed_rev_s = max_wheel_speed_rad_s * cfg.gear_ratio / (2 * math.pi)
        self.encoder_period_s = encoder_period_s
        self.cfg = cfg
        self.units = cs.wheel_units(cfg.gear_ratio, cfg.wheel_directions)  # per wheel
        self.node_ids = tuple(cfg.node_ids)
        # a motor mounted the other way round ([can] wheel_directions) turns and pushes with the other sign
        self.axes = {n: AxisFeedback(n, d * _TWO_PI / cfg.gear_ratio)
                     for n, d in zip(self.node_ids, cfg.wheel_directions)}
        self.reports = BoardReports(self.node_ids)  # telemetry, versions, endpoint values
        self.feedback = tuple(self.axes[n] for n in self.node_ids)  # in wheel order 1, 2, 3
        self.tap = tap or (lambda direction, records, stamp: None)
        self.clock = clock
        self.judge_at_bus_time = judge_at_bus_time
        self.rx = self.tx = self.invalid = self.foreign = self.inconsistent = 0
        self.send_errors = 0  # failed send attempts
        self.send_retries = send_retries
        self.send_failing_since: float | None = None
        self.last_send_error = ""
        self.sent_stamp = 0.0  # when the last frames went out (time.time() domain) [s]
        pad = b"\0" * (cfg.torque_frame_bytes - 4)
        self._torque_pad = pad
        self._torque_ids = tuple(cs.arbitration_id(n, _TORQUE) for n in self.node_ids)
        self._torque_scales = tuple(d / cfg.gear_ratio for d in cfg.wheel_directions)  # wheel -> motor N m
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
                   judge_at_bus_time=not lockstep, send_retries=config.daemon.send_retries)

    @property
    def uses_records(self) -> bool:
        """True when the bus moves frame records (localcan): no can.Message on the loop's path."""
        return self._recv_records is not None

    # -- frames -------------------------------------------------------------------

    def send_message(self, node_id: int, message) -> None:
        self._send_frames([_record(node_id, message)])

    def _request(self, cmd: int) -> None:
        """An RTR request for ``cmd`` to every node."""
        self._send_frames([(cs.arbitration_id(n, cmd), FLAG_RTR, 8, b"") for n in self.node_ids])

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
            if accepted is not None and not fits(accepted, pos, vel, at, self.encoder_period_s) \
                    and (previous is None or not fits(previous, pos, vel, at, self.encoder_period_s)):
                axis.inconsistent += 1
                axis.inconsistent_times.append(now)
                self.inconsistent += 1
                return
            axis.accepted = axis.received
            scale = axis.wheel_per_motor_rev  # as WheelUnits (and the wheel's direction): rev at the motor -> rad
            axis.wheel_angle_rad = pos * scale
            axis.wheel_speed_rad_s = vel * scale
            axis.encoder_time = now
            axis.encoder_stamp = stamp if stamp > 0 else time.time()
            axis.encoder_count += 1
        elif cmd == _HEARTBEAT:
            try:
                hb = cs.Heartbeat.decode(bytes(data))
            except Exception:  # struct.error: too short
                self.invalid += 1
                return
            axis.axis_state, axis.axis_error, axis.heartbeat_time = hb.axis_state, hb.axis_error, now
            axis.heartbeat_count += 1
        else:
            try:
                _, message = cs.decode(arbitration_id, bytes(data))
            except ProtocolError:
                self.invalid += 1
                return
            # telemetry and answers (Get_Error, Get_Version, TxSdo) are kept; our own commands echoed are not
            self.reports.take(arbitration_id >> 5, message, now)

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

    def write(self, wheel_torques) -> bool:
        """Send one Set_Input_Torque per axis (wheel torques [N m], already limited).

        A failed send is retried at once, at most ``send_retries`` times (a full TX queue
        drains in microseconds); True when every frame went out. While sends fail,
        ``send_failing_since`` says since when (time.monotonic()). Real-time path."""
        pad, pack = self._torque_pad, _TORQUE_LAYOUT.pack
        size = 4 + len(pad)
        records = [(frame_id, 0, size, pack(torque * scale) + pad)
                   for frame_id, scale, torque in zip(self._torque_ids, self._torque_scales, wheel_torques)]
        for _ in range(self.send_retries + 1):
            records = self._send_some(records)
            if not records:
                self.send_failing_since = None
                return True
        if self.send_failing_since is None:
            self.send_failing_since = time.monotonic()
        return False

    def _send_some(self, records) -> list:
        """Send ``(arbitration_id, flags, dlc, data)`` records in order until one fails; tap those
        sent and return those not sent. A failure is counted, never raised."""
        sent, stamp = 0, None
        try:
            if self._send_records is not None:
                stamp = self._send_records(records)  # all or none
                sent = len(records)
            else:
                send = self.bus.send
                for arbitration_id, flags, dlc, data in records:
                    send(to_message((0.0, arbitration_id, flags, dlc, data), is_rx=False))
                    sent += 1
        except can.CanError as exc:
            self.send_errors += 1
            self.last_send_error = str(exc)
        if sent:
            self.tx += sent
            self.sent_stamp = stamp = stamp if stamp is not None else time.time()
            self.tap(TX, records[:sent], stamp)
        return records[sent:]

    def _send_frames(self, records) -> None:
        """Send records or raise BusError (the lifecycle's frames, outside the control ticks)."""
        if self._send_some(records):
            raise BusError(f"CAN send failed: {self.last_send_error}")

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

    def axis_states(self) -> dict[int, str]:
        """Axis state and axis error by ODrive's names per node, for a message."""
        return {a.node_id: f"{axis_state_name(a.axis_state)}, {describe_error(a.axis_error)}" for a in self.feedback}

    def encoders_fresh(self, now: float, max_age_s: float) -> bool:
        return all(now - a.encoder_time < max_age_s for a in self.feedback)

    def data_age(self, sent_stamp: float | None = None) -> float:
        """How old the oldest estimate in use was when the last frames went out (or at
        ``sent_stamp``, a log's) [s]: from the estimate's bus time to the send. Real-time safe."""
        a, b, c = self.feedback
        sent = self.sent_stamp if sent_stamp is None else sent_stamp
        return sent - min(a.encoder_stamp, b.encoder_stamp, c.encoder_stamp)

    def newest_estimates(self) -> float:
        """The bus time [s] of the last of the axes' newest estimates (the last node's arrival)."""
        a, b, c = self.feedback
        return max(a.encoder_stamp, b.encoder_stamp, c.encoder_stamp)

    def send_failing_for(self) -> float:
        """How long sends have been failing [s]; 0 while they go out. Real-time safe."""
        since = self.send_failing_since
        return 0.0 if since is None else time.monotonic() - since

    # -- lifecycle -------------------------------------------------------------------

    def request(self, node_id: int, cmd: int) -> None:
        """An RTR request for ``cmd`` to one node (telemetry, Get_Version); a failed send is counted."""
        self._send_some([(cs.arbitration_id(node_id, cmd), FLAG_RTR, 8, b"")])

    def request_heartbeats(self) -> None:
        self._request(_HEARTBEAT)

    def request_encoders(self) -> None:
        self._request(_ENCODER)

    def activate(self) -> None:
        for n in self.node_ids:
            self.send_message(n, cs.ClearErrors(0))
            self.send_message(n, cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH))
            self.send_message(n, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL))

    def safe_stop(self, retry_s: float, estop: bool = False, sleep=time.sleep) -> list[int]:
        """Zero torque on every axis, then IDLE (then Estop, if asked): every frame is tried even
        when some fail, and an axis's pair is sent again until both went out in one round or
        ``retry_s`` has passed, so a bus that comes back within it still gets them. Returns the
        nodes not confirmed stopped. Not for the control ticks: it may sleep."""
        zero = _TORQUE_LAYOUT.pack(0.0) + self._torque_pad
        torque = {n: (frame_id, 0, len(zero), zero) for n, frame_id in zip(self.node_ids, self._torque_ids)}
        idle = {n: _record(n, cs.SetAxisState(cs.AxisState.IDLE)) for n in self.node_ids}
        deadline = time.monotonic() + retry_s
        pending = list(self.node_ids)
        while True:
            torque_sent = [not self._send_some([torque[n]]) for n in pending]
            idle_sent = [not self._send_some([idle[n]]) for n in pending]
            pending = [n for n, a, b in zip(pending, torque_sent, idle_sent) if not (a and b)]
            if not pending or time.monotonic() >= deadline:
                break
            sleep(0.002)
        if estop:
            stops = [_record(n, cs.Estop()) for n in self.node_ids]
            while (stops := [r for r in stops if self._send_some([r])]) and time.monotonic() < deadline:
                sleep(0.002)
        return pending

    @property
    def frames_dropped(self) -> int:
        return int(getattr(self.bus, "frames_dropped", 0))
