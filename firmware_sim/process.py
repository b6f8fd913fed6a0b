"""The motor-board simulator's loop: bus I/O around :mod:`board` and :mod:`plant`.

One loop on one of two clocks of :mod:`omr_rt.realtime.clocks`, as the daemon's:

- real time: a 1 ms firmware tick on the boards' own clock (an overrun skips
  ticks, the plant is advanced by the time that passed). A tick's work starts
  :data:`PREPARE_S` before it; its frames go out at the tick itself, as a
  board's timer sends them, so that their times do not carry Python's
  varying work (a hardware board's jitter is microseconds);
- lockstep: a tick is a step of ``lockstep_step_s`` of simulated time, taken
  once every node has received a Set_Input_Torque since the last one. No wall
  clock enters, so two runs give the same bytes. A node whose state changes
  sends a heartbeat at once (the host waits for it while simulated time
  stands still).

Each tick advances the plant to the tick's time, fires the faults and the
watchdogs that are due, and sends the cyclic messages that are due (encoder
estimates at the [boards] period, once per step in lockstep; heartbeats at
theirs), all in one batch.
"""

from __future__ import annotations

import heapq
import time

import can

from omr_rt.canbus import cansimple as cs
from omr_rt.canbus.frames import to_message
from omr_rt.config import Config
from omr_rt.control.model import RobotModel
from omr_rt.realtime.clocks import LockstepClock, RealtimeClock
from omr_rt.realtime import setup as rt

from . import cyclic
from .board import Boards
from .electrics import equip
from .faults import FaultInjector
from .plant import Plant, plant_units

FIRMWARE_TICK_S = 0.001
PREPARE_S = 0.0003  # real time: a tick's work starts this long before it (about 50 us of it here)
SPLIT_S = 1e-5  # frames closer than this to the plant's time act from it (a batch's frames: one split)
SEND_ERROR_LEASE_S = 0.05  # injected send errors last this long unless renewed: they end with the simulator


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
        # the boards' settings, versions, wiring and misconfigurations, and the physics of what they measure
        self.wheel_of, self.electrics = equip(config, self.boards, self.injector)
        self.plant = Plant(RobotModel.from_config(config.plant_robot()),
                           plant_units(config.can.gear_ratio, sim.motor_directions), sim,
                           config.simulation.initial_pose, config.simulation.initial_velocity)
        self.send_errors = 0
        self.stopping = False
        self.outbox: list = []  # frame records (id, flags, dlc, data) to send at the end of the step
        self._send_records = getattr(bus, "send_records", None)
        self._injecting = False  # send errors injected into the bus now
        self._later: list = []  # (boards' time [s], message) of frames that came after the tick computed
        self.warnings: list[str] = []  # what the real-time set-up could not do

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
        if isinstance(message, int):  # a cyclic or requested message by its id: what the board says now
            message = self.electrics.message(self.boards.axes[node], message)
        if message == "encoder":
            pos, vel = self.plant.encoder_estimate(self.wheel_of[node])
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
                    self.boards.reboot(n)
                self.boards.state_changed.add(n)
        for node in injector.reboot_ends(now):
            self.send_heartbeats(self.node_ids if node is None else (node,))  # booted: IDLE
        for frame_id, data in injector.babble(now, dt):
            self.send_raw(frame_id, data)
        while self.delayed and self.delayed[0][0] <= now:
            _, _, frame_id, data = heapq.heappop(self.delayed)
            self.send_raw(frame_id, data)
        rate, lasting = injector.send_errors(now, SEND_ERROR_LEASE_S)
        if rate or self._injecting:  # the other members' sends fail (localcan), or they stop failing
            self.bus.inject_send_errors(rate, lasting)
            self._injecting = bool(rate and lasting)

    def receive(self, msg: can.Message, now: float) -> None:
        for node, answer in self.boards.handle(msg.arbitration_id | (0x800 if msg.is_extended_id else 0),
                                               bytes(msg.data), msg.is_remote_frame, msg.is_error_frame, now):
            self.send(node, answer)
            if answer != cs.EncoderEstimates.CMD and self.injector.duplicated(node, now):
                self.send(node, answer)  # a second board with this node id answers too

    def send_heartbeats(self, nodes) -> None:
        for node in nodes:
            self.send(node, self.boards.axes[node].heartbeat())

    def send_encoders(self) -> None:
        for node in self.node_ids:
            self.send(node, "encoder")

    # -- the loop -----------------------------------------------------------------

    def _take_frames(self, now_s: float, reached_s: float, end_s: float) -> float:
        """Real time: the frames that came since the last look, each taken at the moment it reached
        the boards (its bus timestamp, on the boards' clock; ``now_s`` is that clock's time now),
        with the plant advanced to that moment first: a torque acts from when it arrived, as a real
        board's current loop (8 kHz) applies it, not from the tick before it nor the tick after, so
        the delay from an estimate to its torque costs the tracking what it costs a real robot. One
        that came after the plant's time ``reached_s`` (in the last PREPARE_S before a tick) acts
        from it. One that came after the tick being computed, ``end_s`` (this process woke late:
        the machine stalled it), waits for the step it came in, so that the tick's estimates show
        only what had reached the boards by then. Returns the plant's time then [s]."""
        wall = time.time()  # bus timestamps are wall-clock time (python-can's, localcan's)
        arrivals = self._later
        while (msg := self.bus.recv(0.0)) is not None:
            arrivals.append((min(now_s, now_s - (wall - msg.timestamp)), msg))
        self._later = []
        for at, msg in arrivals:  # in bus order: the ones kept from a step before come first
            if at > end_s:
                self._later.append((at, msg))
                continue
            at = max(reached_s, at)
            if at - reached_s > SPLIT_S:
                self.electrics.advance_plant(self.boards, self.plant, at - reached_s, at)
                reached_s = at
            self.receive(msg, at)  # a stalled node still listens; it only stops sending
        return reached_s

    def _pump(self, timeout_s: float) -> None:
        """Lockstep, waiting for the host's torques: one frame, and a heartbeat at once from a
        node whose state it changed."""
        self.flush()
        msg = self.bus.recv(timeout_s)
        if msg is None:
            return
        self.receive(msg, self.now)
        boards = self.boards
        if boards.state_changed:
            changed = sorted(boards.state_changed)
            boards.state_changed.clear()
            self.send_heartbeats(changed)

    def run(self, lockstep: bool = False, duration_s: float | None = None) -> None:
        """Until ``stopping`` is set, or ``duration_s`` of simulated time."""
        boards = self.boards
        stop = lambda: self.stopping  # noqa: E731
        sim = self.config.firmware_sim
        if lockstep:
            step = sim.lockstep_step_s
            clock = LockstepClock(step, ready=lambda: len(boards.torque_seen) == len(self.node_ids),
                                  pump=self._pump, stop=stop)
        else:
            step = FIRMWARE_TICK_S
            # the boards' own clock: it ticks its 1 ms by their crystal, drifting against the host's
            # wakes PREPARE_S before each tick (no spin: the work's start need not be exact), and
            # _release sends the tick's frames at the tick (sleep, then spin_s of spin: exact)
            clock = RealtimeClock(step * (1.0 + sim.clock_drift_ppm * 1e-6), stop=stop,
                                  align=sim.phase_s is not None, phase_s=(sim.phase_s or 0.0) - PREPARE_S)
        self.warnings = [] if lockstep else rt.set_up(1000, sim.cpu_affinity, False, sim.sched_fifo_priority)
        self.send_heartbeats(self.node_ids)
        clock.start()
        tick = simulated = 0  # the tick waited for; the ticks the plant has been advanced by
        while duration_s is None or clock.time_of(tick) < duration_s:
            if not clock.wait(tick):
                break
            if lockstep:  # this tick is the step its torques asked for
                boards.torque_seen.clear()
                target = tick + 1
                reached = simulated * step
                release = None
            else:  # on the boards' own time: tick * step at the release (the drift is the host's view of it)
                release = clock.deadline(tick) + PREPARE_S
                now_s = tick * step - (release - time.monotonic())  # past the tick if the wake-up was late
                reached = self._take_frames(now_s, simulated * step, tick * step)
                target = tick
            self._advance(simulated, target, step, reached, report_at_once=lockstep, release=release)
            simulated = target
            tick, _ = clock.advance(tick, time.monotonic())
        self.flush()

    def _release(self, at: float) -> None:
        """Until ``at`` (time.monotonic() [s]): sleep, then spin the last ``spin_s``."""
        rt.sleep_until(at - self.config.firmware_sim.spin_s)
        while time.monotonic() < at:
            pass

    def _advance(self, start: int, end: int, step: float, reached_s: float, report_at_once: bool,
                 release: float | None = None) -> None:
        """The plant from ``reached_s`` (tick ``start``, or later where frames split the step) to tick
        ``end``, then what is due at ``end``, sent in one batch (at ``release``, in real time)."""
        elapsed = end - start
        if elapsed > 0:  # the plant with the torques the motors deliver (the rest of the step), what the boards measure
            self.electrics.step(self.boards, self.plant, elapsed * step, end * step,
                                plant_s=max(0.0, end * step - reached_s))
        self.now = now = end * step
        self.apply_faults(now, max(elapsed, 1) * step)
        fired = self.boards.run_watchdogs(now)
        if report_at_once:
            self.boards.state_changed.difference_update(fired)
        # each board's cyclic messages at its own rates (its settings: the [boards] periods unless a
        # misconfiguration or a setup changed them)
        due = cyclic.due(self.boards, start, end, step, lockstep=report_at_once)
        for node, cmd in due:
            self.send(node, cmd)
        if report_at_once and fired and not any(cmd == cs.Heartbeat.CMD for _, cmd in due):
            self.send_heartbeats(self.node_ids)
        if release is not None:
            self._release(release)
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
            "warnings": self.warnings,
            "bus_voltage_v": round(self.electrics.bus_voltage_v, 3),
            "energy_j": round(self.electrics.energy_j, 3),
            "sdo_writes": self.boards.sdo_writes,
            "fault_actions": {k: v for k, v in self.injector.counts.items() if v},
        }
