"""The control daemon: lifecycle, the fixed-rate loop, safety, logging.

The controller manager of ros2_control's shape: it owns time and calls
``hardware.read`` -> estimation -> ``controller.update`` -> ``hardware.write``
once per tick. The math it calls is the same pure code the offline simulator
and replay use.

Lifecycle: STARTING (wait for every board's heartbeat) -> ARMING (clear errors,
torque mode, closed loop; confirmed by heartbeats) -> RUNNING (the reference;
after its end hold the last pose or stop, per config) -> STOPPING (zero
torque, axes IDLE) -> exit 0. FAULT (stale encoder data, an axis error or an
axis leaving closed loop, a missing heartbeat, NaN in state or command): zero
torque, axes IDLE, the reason logged, exit code 3.

Real time: absolute deadlines on the monotonic clock; each tick records its
wake-up lateness and compute time (read + update + write: from the deadline
to the torques on the bus; the bookkeeping follows); an overrun skips the
missed ticks and counts them. In the spin before a deadline the loop handles
frames as they arrive, as a board's receive interrupt would, so the read at
the deadline finds little left; the next tick's reference (a function of
time alone) is sampled after the write. Lockstep: each tick waits for a
fresh estimate from every axis instead of a deadline (paired with
``firmware-sim --lockstep``).
"""

from __future__ import annotations

import gc
import json
import math
import signal
import time
from dataclasses import dataclass

from . import rt
from .bus import open_bus
from .cansimple import AxisState
from .config import Config
from .controllers import make_controller
from .errors import BusError, ControlFault, OmrError
from .estimation import WheelOdometry
from .hardware import OdriveAxes
from .logread import run_metadata
from .logproc import LogClient
from .model import RobotModel
from .runstats import RunStats
from .replay import SUMMARY_METADATA
from .sdnotify import Notifier
from .trajectories import Hold, check_condition_14, make_trajectory

EXIT_OK, EXIT_FAULT = 0, 3
_CLOSED_LOOP = AxisState.CLOSED_LOOP_CONTROL
_LAST_READ_BEFORE_DEADLINE_S = 30e-6  # a read that handles a tick's frames takes about 10 us


@dataclass
class RunOptions:
    controller: str | None = None
    trajectory: str | None = None
    duration_s: float | None = None
    lockstep: bool = False
    interface: str | None = None
    channel: str | None = None
    log: str | None = None  # explicit file; default: [logging] folder, named by start time


@dataclass
class Outcome:
    exit_code: int = EXIT_OK
    exit_reason: str = ""


class Daemon:
    def __init__(self, config: Config, options: RunOptions, notifier: Notifier | None = None):
        self.config = config
        self.options = options
        self.notifier = notifier or Notifier()
        d = config.daemon
        self.period = 1.0 / d.rate_hz
        self.kind = options.controller or config.controller.kind
        self.trajectory_name = options.trajectory or config.trajectory.name
        traj_cfg = config.trajectory
        trajectory = make_trajectory(traj_cfg, self.trajectory_name)
        # Proposition 2 needs (14) over the whole reference: refuse before any frame is sent
        check_condition_14(trajectory, config.controller, traj_cfg.duration_s)
        self.reference = Hold(trajectory, traj_cfg.duration_s)
        run_for = options.duration_s
        if traj_cfg.at_end == "stop":
            run_for = traj_cfg.duration_s if run_for is None else min(run_for, traj_cfg.duration_s)
        self.run_for = run_for  # None: until SIGTERM (hold the last pose)
        self.model = RobotModel.from_config(config.robot)
        self.controller = make_controller(self.kind, self.model, config.controller)
        self.odometry = WheelOdometry(self.model, config.simulation.initial_pose)
        self.limit = d.torque_limit_nm
        self.stats = RunStats(self.kind, self.trajectory_name, self.period,
                              config.controller.lower_bounds, config.controller.upper_bounds)
        self.outcome = Outcome()
        self.stop_requested: str | None = None
        self.state = "STARTING"
        self.log: LogClient | None = None
        self.hw: OdriveAxes | None = None
        self.t0_wall = time.time()
        self._checked = False  # a first check has taken the encoder counts
        self._reference_ahead = (-1, None)  # (tick, reference sampled for it after the tick before)
        self._sim_time = 0.0  # lockstep: the time of the tick being waited for [s]
        self.log_failed_at: float | None = None
        self.stale_ticks = 0
        self.loss = 0.0  # running fraction of encoder estimates lost
        boards = config.firmware_sim.encoder_period_s or self.period
        self._expected_per_tick = len(config.can.node_ids) * self.period / boards
        self.warnings: list[str] = []

    # -- events and logging --------------------------------------------------------

    def event(self, level: str, name: str, detail: str = "") -> None:
        if self.log is not None:
            self.log.add(("e", time.time_ns(), time.time() - self.t0_wall, level, name, detail))
            self.log.flush()

    def _tap(self, direction: int, records: list, stamp) -> None:
        if self.log is not None:
            self.log.add(("f", direction, records, stamp))

    def _transition(self, state: str, detail: str = "") -> None:
        self.state = state
        self.event("info", state.lower(), detail)
        self.notifier.status(f"{state}{': ' + detail if detail else ''}")

    # -- set-up ------------------------------------------------------------------------

    def _realtime_setup(self) -> None:
        d = self.config.daemon
        steps = [rt.set_timer_slack(d.timer_slack_ns)]
        if d.cpu_affinity:
            steps.append(rt.set_affinity(d.cpu_affinity))
        if d.lock_memory:
            steps.append(rt.lock_memory())
        if d.sched_fifo_priority:
            steps.append(rt.set_fifo(d.sched_fifo_priority))
        self.warnings = [w for w in steps if w]

    def _install_signals(self):
        def request_stop(signum, frame):
            self.stop_requested = signal.Signals(signum).name

        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGTERM, signal.SIGINT)}
        return previous

    # -- phases ------------------------------------------------------------------------

    def _wait_for(self, timeout: float, done, feed: bool = False, poll_heartbeats: bool = False) -> bool:
        """Process frames until done() or timeout; feed the watchdogs with zero torque meanwhile."""
        hw = self.hw
        deadline = time.monotonic() + timeout
        next_feed = next_poll = 0.0
        while time.monotonic() < deadline:
            if self.stop_requested:
                return False
            if done():
                return True
            now = time.monotonic()
            if feed and now >= next_feed:
                hw.write((0.0, 0.0, 0.0))
                next_feed = now + 0.005
            if poll_heartbeats and now >= next_poll:
                hw.request_heartbeats()
                next_poll = now + 0.25
            hw.wait(0.002 if feed else 0.02)
            if self.log is not None:
                self.log.flush()
        return done()

    def _check_axes(self, now: float) -> None:
        """Raise ControlFault on stale data, an axis error or a lost heartbeat.

        In lockstep, wall-clock ages mean nothing (simulated time stands still
        between ticks); stale data is caught by the lockstep timeout instead."""
        d = self.config.daemon
        ages = not self.options.lockstep
        max_age, max_silence, burst = d.max_encoder_age_s, d.heartbeat_timeout_s, d.max_inconsistent_per_s
        new, stale = 0, False
        for axis in self.hw.axis_list:
            if ages and now - axis.encoder_time > max_age:
                age_ms = (now - axis.encoder_time) * 1e3
                raise ControlFault(f"encoder data of node {axis.node_id} is {age_ms:.1f} ms old "
                                   f"(limit {max_age * 1e3:.1f} ms)")
            if axis.axis_error:
                raise ControlFault(f"node {axis.node_id} reports axis error 0x{axis.axis_error:08X}")
            if axis.axis_state != _CLOSED_LOOP:
                raise ControlFault(f"node {axis.node_id} left closed loop (axis state {axis.axis_state})")
            if ages and now - axis.heartbeat_time > max_silence:
                raise ControlFault(f"no heartbeat from node {axis.node_id} for "
                                   f"{(now - axis.heartbeat_time) * 1e3:.0f} ms")
            times = axis.inconsistent_times
            if len(times) > burst and now - times[-1 - burst] < 1.0:
                raise ControlFault(f"inconsistent encoder data on node {axis.node_id}: more than "
                                   f"{burst} estimates in 1 s did not fit its motion "
                                   "(a second board with this node id, or a corrupt link)")
            count = axis.encoder_count
            new += count - axis.checked_count
            stale = stale or count == axis.checked_count
            axis.checked_count = count
        if ages and self._checked:  # sporadic loss rides through; sustained loss below the age limit does not
            self.stale_ticks += stale
            # frames received against frames due, averaged over about a second: late
            # frames (jitter) make up for their tick, lost ones do not
            self.loss += (1.0 - new / self._expected_per_tick - self.loss) * self.period
            if self.loss > d.max_encoder_loss:
                raise ControlFault(f"encoder loss {self.loss:.0%} of estimates over the last second "
                                   f"(limit {d.max_encoder_loss:.0%})")
        self._checked = True

    def _tick(self, tick: int, now: float):
        """One read -> update -> write, after hw.read(). Real-time path.

        Returns what the bookkeeping after the write (:meth:`_record`) needs."""
        self._check_axes(now)
        angles, speeds = self.hw.wheel_state()
        q, qdot = self.odometry.update(angles, speeds)
        t = tick * self.period
        ahead, ref = self._reference_ahead
        if ahead != tick:  # not sampled ahead (the first tick, or ticks were skipped)
            ref = self.reference.sample(t)
        out = self.controller.update(q, qdot, ref)
        lim, (t0, t1, t2) = self.limit, out.tau
        tau = (-lim if t0 < -lim else lim if t0 > lim else t0, -lim if t1 < -lim else lim if t1 > lim else t1,
               -lim if t2 < -lim else lim if t2 > lim else t2)
        # a NaN or an infinity anywhere makes the sum non-finite (finite values overflow it only
        # beyond 1e307, which is a fault as well)
        if not math.isfinite(q[0] + q[1] + q[2] + qdot[0] + qdot[1] + qdot[2] + tau[0] + tau[1] + tau[2]):
            raise ControlFault(f"NaN or infinity in state or command at t = {t:.3f} s")
        self.hw.write(tau)
        return tick, t, q, qdot, ref, tau, out

    def _record(self, step) -> None:
        """The bookkeeping of a tick, after its torques are on the bus."""
        tick, t, q, qdot, ref, tau, out = step
        self.stats.frames["torque_commands"] += 3
        if self.log is not None:
            self.log.add(("s", time.time_ns(), t, q, qdot, ref.q, ref.qdot, tau, out.tau_ct, out.tau_lv,
                          out.f, out.a))
        self.stats.add_state(t, q, qdot, ref.q, tau)
        # the reference is a function of time alone: the next tick's is ready before its deadline
        self._reference_ahead = (tick + 1, self.reference.sample((tick + 1) * self.period))

    def _run_realtime(self) -> None:
        hw, stats, period = self.hw, self.stats, self.period
        d = self.config.daemon
        fresh = lambda: all(time.monotonic() - a.encoder_time < d.max_encoder_age_s  # noqa: E731
                            for a in hw.axes.values())
        if not self._wait_for(d.max_encoder_age_s * 10 + 0.5, fresh, feed=True):
            if self.stop_requested:
                return
            raise ControlFault("no fresh encoder estimates after arming")
        watchdog_every = self.notifier.watchdog_interval_s
        next_watchdog = next_status = 0.0
        start = time.monotonic()
        tick = 0
        spin = d.spin_s
        log = self.log
        read, monotonic = hw.read, time.monotonic
        while True:
            deadline = start + tick * period
            rt.sleep_until(deadline - spin)
            # the spin: frames are handled as they arrive, until a read could delay the wake-up
            while (now := monotonic()) < deadline:
                if deadline - now > _LAST_READ_BEFORE_DEADLINE_S:
                    read()
            wake = read()
            lateness = wake - deadline
            step = self._tick(tick, wake)
            done = monotonic()
            compute = done - wake  # read, update, write: from the deadline's data to torques on the bus
            self._record(step)
            # an overrun skips the ticks whose deadlines passed, it never bursts
            next_tick = tick + 1
            missed = max(0, int((done - start) / period) - next_tick + 1)
            stats.add_timing(lateness * 1e6, compute * 1e6, missed)
            if log is not None:
                log.add(("t", time.time_ns(), tick, lateness * 1e6, compute * 1e6, missed))
                log.flush()
                if log.failed and self.log_failed_at is None:
                    self._log_failed(tick * period)
            tick = next_tick + missed
            if self.stop_requested or (self.run_for is not None and tick * period >= self.run_for - 1e-9):
                return
            if watchdog_every and done >= next_watchdog:
                self.notifier.watchdog()
                next_watchdog = done + watchdog_every
            if done >= next_status:
                if next_status:
                    self.notifier.status(f"RUNNING t={tick * period:.1f}s ticks={stats.ticks} "
                                         f"misses={stats.deadline_misses}")
                next_status = done + d.status_interval_s

    def _run_lockstep(self) -> None:
        hw, period = self.hw, self.period
        timeout = self.config.daemon.lockstep_timeout_s
        axes = list(hw.axes.values())
        seen = [a.encoder_count for a in axes]
        hw.request_encoders()
        watchdog_every = self.notifier.watchdog_interval_s
        next_watchdog = 0.0
        tick = 0
        while True:
            self._sim_time = tick * period
            deadline = time.monotonic() + timeout
            while any(a.encoder_count == s for a, s in zip(axes, seen)):
                if self.stop_requested:
                    return
                if not hw.wait(max(0.0, min(0.1, deadline - time.monotonic()))) and time.monotonic() > deadline:
                    raise ControlFault(f"lockstep: no encoder estimates for {timeout:.1f} s")
            hw.read()  # anything else queued (heartbeats)
            seen = [a.encoder_count for a in axes]
            wake = time.monotonic()
            step = self._tick(tick, self._sim_time)
            compute = time.monotonic() - wake
            self._record(step)
            self.stats.add_timing(0.0, compute * 1e6, 0)
            if self.log is not None:
                self.log.add(("t", time.time_ns(), tick, 0.0, compute * 1e6, 0))
                self.log.flush()
                if self.log.failed and self.log_failed_at is None:
                    self._log_failed(tick * period)
            tick += 1
            if self.stop_requested or (self.run_for is not None and tick * period >= self.run_for - 1e-9):
                return
            if watchdog_every and wake >= next_watchdog:
                self.notifier.watchdog()
                next_watchdog = wake + watchdog_every

    def _log_failed(self, t: float) -> None:
        """The logger is gone (disk full, or it died): go on controlling, or stop, per config."""
        self.log_failed_at = t  # in the summary: the log itself cannot say it any more
        if self.config.logging.on_failure == "stop":
            self.stop_requested = "logging failed"

    # -- the whole run -----------------------------------------------------------------

    def run(self) -> dict:
        cfg = self.config
        d = cfg.daemon
        interface = self.options.interface or cfg.can.interface
        channel = self.options.channel or cfg.can.channel
        previous = self._install_signals()
        try:
            if cfg.logging.enabled:
                # fork the logger before the bus exists (it holds no bus sockets) and before
                # the real-time set-up (it must not inherit SCHED_FIFO or the loop's CPU)
                info = run_metadata(self.kind, self.trajectory_name, self.period, cfg.controller.lower_bounds,
                                    cfg.controller.upper_bounds, "lockstep" if self.options.lockstep else "realtime")
                self.log = LogClient(cfg.logging.folder, self.options.log, cfg.source, cfg.text,
                                     cfg.logging.chunk_interval_s, cfg.logging.rotate_bytes, cfg.logging.rotate_s,
                                     info, loop_cpus=d.cpu_affinity)
            self._realtime_setup()
            for warning in self.warnings:
                self.event("warning", "realtime", warning)
            bus = open_bus(interface, channel, cfg.can.bitrate)
            # lockstep runs on simulated time: the estimates' spacing is the step, whatever the host's speed
            clock = (lambda: self._sim_time) if self.options.lockstep else time.monotonic
            self.hw = OdriveAxes(bus, cfg.can, tap=self._tap, clock=clock,
                                 max_wheel_speed_rad_s=d.max_wheel_speed_rad_s,
                                 encoder_period_s=min(self.period, cfg.firmware_sim.encoder_period_s or 1.0))
            self.event("info", "starting", f"bus {interface}:{channel}, controller {self.kind}, "
                                           f"trajectory {self.trajectory_name}, "
                                           f"{'lockstep' if self.options.lockstep else f'{d.rate_hz:g} Hz'}")
            try:
                self._run_phases()
            finally:
                bus.shutdown()
        except ControlFault as exc:
            if self.state != "FAULT":  # a fault before arming: nothing to stop, but say it
                self.state = "FAULT"
                self.event("fault", "fault", str(exc))
            self.outcome = Outcome(EXIT_FAULT, f"fault: {exc}")
        except OmrError as exc:
            self.outcome = Outcome(exc.exit_code, f"error: {exc}")
            self.event("fault", "error", str(exc))
        finally:
            gc.enable()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.notifier.stopping(self.outcome.exit_reason)
            summary = self.summary(interface, channel)
            if self.log is not None:
                self.log.add(("m", SUMMARY_METADATA, {"json": json.dumps(summary)}))
                self.log.close()
            self.notifier.close()
        return summary

    def _run_phases(self) -> None:
        d = self.config.daemon
        hw = self.hw
        nodes = hw.axes.values()
        if not self._wait_for(d.startup_timeout_s, lambda: all(a.heartbeat_time > -math.inf for a in nodes),
                              poll_heartbeats=True):
            if self.stop_requested:
                return self._stop(f"{self.stop_requested} while starting")
            missing = [a.node_id for a in nodes if a.heartbeat_time == -math.inf]
            raise ControlFault(f"no heartbeat from node(s) {missing} within {d.startup_timeout_s:g} s")
        self._transition("ARMING")
        try:
            hw.activate()
            armed = lambda: all(a.axis_state == AxisState.CLOSED_LOOP_CONTROL and not a.axis_error  # noqa: E731
                                for a in nodes)
            if not self._wait_for(d.arming_timeout_s, armed, feed=not self.options.lockstep):
                if self.stop_requested:
                    return self._stop(f"{self.stop_requested} while arming")
                states = {a.node_id: (a.axis_state, hex(a.axis_error)) for a in nodes}
                raise ControlFault(f"axes not in closed loop within {d.arming_timeout_s:g} s: {states}")
            self._transition("RUNNING", f"{self.kind} on {self.trajectory_name}")
            self.notifier.ready(f"RUNNING {self.kind} on {self.trajectory_name}")
            if d.freeze_gc:
                rt.freeze_garbage_collection()
            if self.options.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except ControlFault as exc:
            self._safe_stop()
            self.event("fault", "fault", str(exc))
            self.state = "FAULT"
            raise
        self._stop(self.stop_requested or "reference finished")

    def _safe_stop(self) -> None:
        try:
            self.hw.deactivate()
        except BusError as exc:
            self.event("fault", "stop-failed", str(exc))

    def _stop(self, reason: str) -> None:
        self._transition("STOPPING", reason)
        self._safe_stop()
        self.outcome = Outcome(EXIT_OK, f"stopped: {reason}")
        self.state = "FINISHED"

    # -- the summary ---------------------------------------------------------------------

    def summary(self, interface: str, channel: str) -> dict:
        hw = self.hw
        if hw is not None:
            self.stats.frames.update(rx=hw.rx, tx=hw.tx, invalid=hw.invalid, dropped=hw.frames_dropped,
                                     foreign=hw.foreign, inconsistent=hw.inconsistent)
        return self.stats.result(
            log=str(self.log.first_path) if self.log else None,
            log_dropped_batches=self.log.dropped_batches if self.log else 0,
            bus=f"{interface}:{channel}",
            mode="lockstep" if self.options.lockstep else "realtime",
            state=self.state,
            exit_reason=self.outcome.exit_reason,
            exit_code=self.outcome.exit_code,
            warnings=self.warnings,
            bitrate=self.config.can.bitrate,
            stale_ticks=self.stale_ticks,
            log_failed_at_s=self.log_failed_at,
        )
