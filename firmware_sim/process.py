"""The motor-board simulator's loop: bus I/O around :mod:`board` and :mod:`plant`.

Real time: a 1 ms firmware tick on the monotonic clock. Each tick drains the
received frames, runs the watchdogs, advances the plant by the wall time that
passed, and sends the cyclic messages that are due (encoder estimates and
heartbeats at their configured periods, once per tick at most, never a burst).

Lockstep: simulated time advances by ``lockstep_step_s`` each time every node
has received a Set_Input_Torque since the last step; then each node sends its
encoder estimate. Heartbeats follow simulated time, and a node whose state
changes sends one at once (the host waits for them while simulated time
stands still). No wall clock enters, so two runs give the same bytes.
"""

from __future__ import annotations

import heapq
import time

import can

from omr_rt import cansimple as cs
from omr_rt.config import Config
from omr_rt.frames import to_message
from omr_rt.model import RobotModel
from omr_rt.rt import set_timer_slack, sleep_until

from .board import Axis, Boards
from .faults import FaultInjector
from .plant import Plant

FIRMWARE_TICK_S = 0.001


class Simulator:
    def __init__(self, config: Config, bus: can.BusABC, faults=()):
        self.config = config
        self.injector = FaultInjector(faults)
        self.delayed: list = []  # (due, seq, frame id, data) of delayed encoder frames
        self.now = 0.0
        self.bus = bus
        sim = config.firmware_sim
        self.node_ids = tuple(config.can.node_ids)
        self.boards = Boards.create(self.node_ids, sim.torque_limit_nm, sim.watchdog_timeout_s)
        units = cs.WheelUnits(config.can.gear_ratio)
        self.plant = Plant(RobotModel.from_config(config.plant_robot()), units, sim,
                           config.simulation.initial_pose, config.simulation.initial_velocity)
        self.send_errors = 0
        self.stopping = False
        self.outbox: list = []  # frame records (id, flags, dlc, data) to send at the end of the step
        self._send_records = getattr(bus, "send_records", None)

    # -- frames ------------------------------------------------------------------

    def send_raw(self, frame_id: int, data: bytes) -> None:
        """Queue one frame; :meth:`flush` puts a step's frames on the bus together."""
        self.outbox.append((frame_id, 0, len(data), data))

    def flush(self) -> None:
        """Send the queued frame records in order: one hold of the bus lock where the bus has
        ``send_records`` (localcan), else one ``send`` each."""
        records, self.outbox = self.outbox, []
        if not records:
            return
        counters = self.boards.counters
        if self._send_records is not None:
            try:
                self._send_records(records)
                counters.frames_out += len(records)
            except can.CanError:
                self.send_errors += len(records)
            return
        for record in records:
            try:
                self.bus.send(to_message((0.0, *record), is_rx=False))
                counters.frames_out += 1
            except can.CanError:
                self.send_errors += 1

    def send(self, node: int, message) -> None:
        if self.injector.silent(node, self.now):
            return  # stalled or rebooting: the node sends nothing
        if message == "encoder":
            pos, vel = self.plant.encoder_estimate(self.node_ids.index(node))
            frame_id, data = cs.encode(node, cs.EncoderEstimates(pos, vel))
            for offset in self.injector.spoofs(node, self.now):  # a second board with this node id
                self.send_raw(frame_id, cs.EncoderEstimates(pos + offset, vel).encode())
            decided = self.injector.encoder_frame(node, data, self.now)
            if decided is None:
                return
            delay, data = decided
            if delay > 0:
                heapq.heappush(self.delayed, (self.now + delay, len(self.delayed), frame_id, data))
                return
            self.send_raw(frame_id, data)
            return
        self.send_raw(*cs.encode(node, message))

    def apply_faults(self, now: float, dt: float) -> None:
        """One-shot faults, reboots ending, babble and delayed frames due at ``now``."""
        injector = self.injector
        for kind, node, code in injector.due_events(now):
            nodes = self.node_ids if node is None else (node,)
            for n in nodes:
                if kind == "axis-error":
                    self.boards.axes[n].disarm(code)
                else:  # reboot: power lost; the silence is injector.silent()
                    self.boards.axes[n] = Axis(n, self.boards.axes[n].torque_limit_nm,
                                               self.boards.axes[n].watchdog_timeout_s)
                self.boards.state_changed.add(n)
        for node in injector.reboot_ends(now):
            self.send_heartbeats(self.node_ids if node is None else (node,))  # booted: IDLE
        for frame_id, data in injector.babble(now, dt):
            self.send_raw(frame_id, data)
        while self.delayed and self.delayed[0][0] <= now:
            _, _, frame_id, data = heapq.heappop(self.delayed)
            self.send_raw(frame_id, data)

    def receive(self, msg: can.Message, now: float) -> None:
        for node, answer in self.boards.handle(msg.arbitration_id | (0x800 if msg.is_extended_id else 0),
                                               bytes(msg.data), msg.is_remote_frame, msg.is_error_frame, now):
            self.send(node, answer)

    def send_heartbeats(self, nodes) -> None:
        for node in nodes:
            self.send(node, self.boards.axes[node].heartbeat())

    def send_encoders(self) -> None:
        for node in self.node_ids:
            self.send(node, "encoder")

    # -- loops -------------------------------------------------------------------

    def run_realtime(self, duration_s: float | None = None) -> None:
        set_timer_slack(1000)
        sim = self.config.firmware_sim
        enc_ticks = max(1, round(sim.encoder_period_s / FIRMWARE_TICK_S)) if sim.encoder_period_s else 0
        hb_ticks = max(1, round(sim.heartbeat_period_s / FIRMWARE_TICK_S)) if sim.heartbeat_period_s else 0
        start = time.monotonic()
        tick = 0
        self.send_heartbeats(self.node_ids)
        while not self.stopping:
            now = time.monotonic() - start
            self.now = now
            if duration_s is not None and now >= duration_s:
                break
            while True:
                msg = self.bus.recv(0.0)
                if msg is None:
                    break
                self.receive(msg, now)  # a stalled node still listens; it only stops sending
            self.boards.run_watchdogs(now)
            self.apply_faults(now, FIRMWARE_TICK_S)
            due = int(now / FIRMWARE_TICK_S)  # firmware ticks that wall time has reached
            if due > tick:
                self.plant.advance(self.boards.motor_torques(), (due - tick) * FIRMWARE_TICK_S)
                crossed = range(tick + 1, due + 1)
                if enc_ticks and any(k % enc_ticks == 0 for k in crossed):
                    self.send_encoders()
                if hb_ticks and any(k % hb_ticks == 0 for k in crossed):
                    self.send_heartbeats(self.node_ids)
                tick = due
            self.flush()
            sleep_until(start + (tick + 1) * FIRMWARE_TICK_S)
        self.flush()

    def run_lockstep(self, duration_s: float | None = None) -> None:
        sim = self.config.firmware_sim
        step = sim.lockstep_step_s
        hb_steps = max(1, round(sim.heartbeat_period_s / step)) if sim.heartbeat_period_s else 0
        steps = 0
        boards = self.boards
        self.send_heartbeats(self.node_ids)
        while not self.stopping:
            now = steps * step
            self.now = now
            if duration_s is not None and now >= duration_s:
                break
            self.flush()
            msg = self.bus.recv(0.1)
            if msg is None:
                continue
            self.receive(msg, now)
            if boards.state_changed:
                changed = sorted(boards.state_changed)
                boards.state_changed.clear()
                self.send_heartbeats(changed)
            if len(boards.torque_seen) == len(self.node_ids):
                boards.torque_seen.clear()
                self.plant.advance(boards.motor_torques(), step)
                steps += 1
                self.now = steps * step
                self.apply_faults(self.now, step)
                fired = boards.run_watchdogs(steps * step)
                boards.state_changed.difference_update(fired)
                self.send_encoders()
                if fired or (hb_steps and steps % hb_steps == 0):
                    self.send_heartbeats(self.node_ids)
        self.flush()

    def summary(self) -> dict:
        return {
            **self.boards.counters.as_dict(),
            "send_errors": self.send_errors,
            "simulated_s": round(self.plant.time_s, 6),
            "pose": [round(v, 6) for v in self.plant.q],
            "axis_states": {str(n): a.state for n, a in self.boards.axes.items()},
            "axis_errors": {str(n): a.errors for n, a in self.boards.axes.items()},
            "faults": [f.describe() for f in self.injector.faults],
            "fault_actions": {k: v for k, v in self.injector.counts.items() if v},
        }
