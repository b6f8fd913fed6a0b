"""Three simulated ODrive axes: the CANSimple state machine, pure.

``Boards.handle`` takes one received frame and the simulated time, changes the
axes and returns the frames to answer with; ``Boards.tick`` runs the watchdog
and the cyclic messages. No bus and no clock in here, so the real-time and the
lockstep loops of :mod:`firmware_sim.process` share it, and tests drive it
directly.

Behaviour, after ODrive 0.6.x:
- IDLE at boot. Set_Axis_State(CLOSED_LOOP_CONTROL) arms the axis unless an
  error is active (then it stays IDLE with Procedure_Result DISARMED).
- Torque is applied only in CLOSED_LOOP_CONTROL with TORQUE_CONTROL, clamped to
  the torque limit. TORQUE_RAMP is treated as PASSTHROUGH (no ramp model).
- Estop disarms with ESTOP_REQUESTED; Clear_Errors clears all errors.
- The watchdog (when its timeout is > 0) is fed by every valid
  Set_Input_Torque; an armed axis not fed within the timeout sets
  WATCHDOG_TIMER_EXPIRED and drops to IDLE.
- Bad input is counted and ignored: unknown commands, frames for other nodes,
  short payloads, NaN or infinite torques (rejected, do not feed the
  watchdog), error frames.
- Settings are endpoints (:mod:`firmware_sim.settings`): RxSdo reads answer
  with TxSdo, writes change them (0.6.10 sends no confirmation); the watchdog
  and the cyclic messages follow them. Reboot(save_configuration) keeps them
  over the reboot, a plain reboot returns to the saved ones.
- Get_* requests are RTR frames or data frames with no payload (as ODrive's
  own examples send Get_Version); Get_Version answers with the board's
  versions, telemetry requests with ``(node, cmd)`` for the process to fill in
  from its physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from omr_rt.boards.endpoints import Endpoint
from omr_rt.canbus import cansimple as cs
from omr_rt.errors import ProtocolError

from . import settings as sim_settings

TELEMETRY_CMDS = {cls.CMD for cls in cs.TELEMETRY} - {cs.ErrorStatus.CMD}  # filled in by the process


@dataclass
class Axis:
    node_id: int
    torque_limit_nm: float
    watchdog_timeout_s: float
    state: int = cs.AxisState.IDLE
    errors: int = 0
    disarm_reason: int = 0
    procedure_result: int = cs.ProcedureResult.SUCCESS
    control_mode: int = cs.ControlMode.POSITION  # ODrive's default until told otherwise
    input_mode: int = cs.InputMode.PASSTHROUGH
    torque_setpoint_nm: float = 0.0
    last_feed_s: float = 0.0
    settings: dict | None = None  # endpoint path -> value (None: the watchdog's two only)
    saved: dict | None = None  # what a reboot returns to
    version: cs.GetVersion = cs.GetVersion(2, 5, 2, 0, 0, 6, 10, 0)

    def __post_init__(self) -> None:
        if self.settings is None:
            self.settings = {"axis0.config.enable_watchdog": self.watchdog_timeout_s > 0,
                             "axis0.config.watchdog_timeout": self.watchdog_timeout_s}
        if self.saved is None:
            self.saved = dict(self.settings)

    def rate_ms(self, cmd: int) -> int:
        """The period of cyclic message ``cmd`` [ms] as set; 0: not sent; None: not a setting here."""
        value = self.settings.get(sim_settings.RATE_SETTINGS.get(cmd, ""))
        return None if value is None else int(value)

    @property
    def armed(self) -> bool:
        return self.state == cs.AxisState.CLOSED_LOOP_CONTROL

    def applied_torque(self) -> float:
        """Motor torque [N m] the axis produces now."""
        if self.armed and self.control_mode == cs.ControlMode.TORQUE_CONTROL:
            return self.torque_setpoint_nm
        return 0.0

    def disarm(self, error: int) -> None:
        self.errors |= error
        self.disarm_reason = error
        self.state = cs.AxisState.IDLE
        self.procedure_result = cs.ProcedureResult.DISARMED
        self.torque_setpoint_nm = 0.0

    def heartbeat(self) -> cs.Heartbeat:
        return cs.Heartbeat(self.errors, self.state, self.procedure_result, True)

    def request_state(self, requested: int, now: float) -> None:
        if requested == cs.AxisState.CLOSED_LOOP_CONTROL:
            if self.errors:
                self.state = cs.AxisState.IDLE
                self.procedure_result = cs.ProcedureResult.DISARMED
                return
            self.state = requested
            self.procedure_result = cs.ProcedureResult.SUCCESS
            self.last_feed_s = now  # arming starts the watchdog afresh
            self.torque_setpoint_nm = 0.0
        elif requested == cs.AxisState.IDLE:
            self.state = requested
            self.torque_setpoint_nm = 0.0
        # other states (calibration) are not simulated: ignored

    def watchdog(self, now: float) -> bool:
        """True when the watchdog fired just now."""
        timeout = self.settings["axis0.config.watchdog_timeout"]
        if self.armed and self.settings["axis0.config.enable_watchdog"] and timeout > 0 and \
                now - self.last_feed_s > timeout:
            self.disarm(cs.AxisError.WATCHDOG_TIMER_EXPIRED)
            return True
        return False


@dataclass
class Counters:
    frames_in: int = 0
    frames_out: int = 0
    invalid: int = 0
    other_nodes: int = 0
    error_frames: int = 0
    rejected_torques: int = 0
    watchdog_trips: int = 0
    estops: int = 0
    torque_commands: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class Boards:
    """The three axes on one bus, by node id."""

    axes: dict[int, Axis]
    counters: Counters = field(default_factory=Counters)
    state_changed: set = field(default_factory=set)  # nodes whose heartbeat changed since asked
    torque_seen: set = field(default_factory=set)  # nodes that sent Set_Input_Torque since asked
    sdo_writes: int = 0
    settings_version: int = 0  # counts changes of any board's settings (the cyclic schedule is kept until one)

    @classmethod
    def create(cls, node_ids, torque_limit_nm: float, watchdog_timeout_s: float) -> "Boards":
        return cls({n: Axis(n, torque_limit_nm, watchdog_timeout_s) for n in node_ids})

    def motor_torques(self) -> tuple[float, ...]:
        return tuple(axis.applied_torque() for axis in self.axes.values())

    def reboot(self, node: int) -> Axis:
        """Power cycled: a fresh axis with the saved settings."""
        old = self.axes[node]
        fresh = Axis(node, old.torque_limit_nm, old.watchdog_timeout_s, settings=dict(old.saved),
                     saved=old.saved, version=old.version)
        self.axes[node] = fresh
        self.state_changed.add(node)
        self.settings_version += 1
        return fresh

    def handle(self, arbitration_id: int, data: bytes, is_rtr: bool, is_error: bool, now: float):
        """Apply one received frame; returns [(node, message)] to send back."""
        self.counters.frames_in += 1
        if is_error:
            self.counters.error_frames += 1
            return []
        node, cmd = cs.split_id(arbitration_id)
        axis = self.axes.get(node)
        if axis is None or arbitration_id > 0x7FF:
            self.counters.other_nodes += 1
            return []
        if is_rtr or (not data and cmd in REQUESTS):
            return self._answer_request(axis, cmd)
        try:
            _, message = cs.decode(arbitration_id, data)
        except ProtocolError:
            self.counters.invalid += 1
            return []
        return self._apply(axis, message, now)

    def _answer_request(self, axis: Axis, cmd: int):
        """A request (RTR, or an empty data frame) answered: the version is the board's own; any
        other message by its id, which the process fills in as the board would send it now
        (:meth:`firmware_sim.electrics.Electrics.message`, as for a cyclic message)."""
        if cmd == cs.GetVersion.CMD:
            return [(axis.node_id, axis.version)]
        if cmd in REQUESTS:
            return [(axis.node_id, cmd)]
        self.counters.invalid += 1
        return []

    def _sdo(self, axis: Axis, message: cs.RxSdo):
        path = _PATHS.get(message.endpoint_id)
        if path is None:
            self.counters.invalid += 1
            return []
        endpoint = _ENDPOINTS[path]
        if message.opcode == cs.SdoOpcode.READ:
            value = axis.settings.get(path, 0)
            return [(axis.node_id, cs.TxSdo(endpoint.id, endpoint.pack(value)))]
        if message.opcode == cs.SdoOpcode.WRITE and path in sim_settings.WRITABLE and len(message.value) >= 1:
            axis.settings[path] = endpoint.unpack(message.value.ljust(4, b"\0"))
            self.sdo_writes += 1
            self.settings_version += 1
        else:
            self.counters.invalid += 1
        return []

    def _apply(self, axis: Axis, message, now: float):
        if isinstance(message, cs.SetInputTorque):
            self.torque_seen.add(axis.node_id)
            torque = message.torque_nm
            if not math.isfinite(torque):
                self.counters.rejected_torques += 1
                return []
            limit = axis.torque_limit_nm
            axis.torque_setpoint_nm = max(-limit, min(limit, torque))
            axis.last_feed_s = now
            self.counters.torque_commands += 1
        elif isinstance(message, cs.SetAxisState):
            axis.request_state(message.requested_state, now)
            self.state_changed.add(axis.node_id)
        elif isinstance(message, cs.SetControllerMode):
            axis.control_mode, axis.input_mode = message.control_mode, message.input_mode
        elif isinstance(message, cs.ClearErrors):
            axis.errors = axis.disarm_reason = 0
            axis.procedure_result = cs.ProcedureResult.SUCCESS
            self.state_changed.add(axis.node_id)
        elif isinstance(message, cs.Estop):
            axis.disarm(cs.AxisError.ESTOP_REQUESTED)
            self.counters.estops += 1
            self.state_changed.add(axis.node_id)
        elif isinstance(message, cs.Reboot):
            if message.action == cs.RebootAction.SAVE_CONFIGURATION:
                axis.saved = dict(axis.settings)
            self.reboot(axis.node_id)
        elif isinstance(message, cs.RxSdo):
            return self._sdo(axis, message)
        else:
            self.counters.invalid += 1  # a board -> host message sent to the board
        return []

    def run_watchdogs(self, now: float) -> list[int]:
        """Nodes whose watchdog fired at ``now``."""
        fired = [n for n, axis in self.axes.items() if axis.watchdog(now)]
        self.counters.watchdog_trips += len(fired)
        self.state_changed.update(fired)
        return fired


REQUESTS = TELEMETRY_CMDS | {cs.GetVersion.CMD, cs.ErrorStatus.CMD, cs.Heartbeat.CMD, cs.EncoderEstimates.CMD}
_ENDPOINTS = {path: Endpoint(path, sim_settings.IDS[path], kind) for path, kind, _ in sim_settings.ENDPOINTS}
_PATHS = {endpoint.id: path for path, endpoint in _ENDPOINTS.items()}
