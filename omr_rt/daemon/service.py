"""The control daemon (``omr-rt run``): its resources, its lifecycle, its outcome.

It opens the logger process, sets up real time, opens the bus and the
hardware component, then runs the phases of :mod:`omr_rt.daemon.phases` on the
one loop of :mod:`omr_rt.daemon.loop`: the pre-run phases on a short fixed
period, the control phase on a fixed period at ``[daemon] rate_hz`` or, with
``lockstep``, on fresh estimates (paired with ``firmware-sim --lockstep``).

Outcome: a stop (SIGTERM, SIGINT, the end of the reference, a logging failure
with ``on_failure = "stop"``) sends zero torque and IDLE and exits 0; a FAULT
(see :mod:`omr_rt.daemon.safety` and the phases) sends zero torque and IDLE,
logs the reason and exits 3; a bus or log error exits 1.
"""

from __future__ import annotations

import gc
import json
import signal
import time
from dataclasses import dataclass

from ..canbus.bus import open_bus
from ..config import Config
from ..control.controllers import make_controller
from ..control.estimation import WheelOdometry
from ..control.model import RobotModel
from ..control.step import ControlStep
from ..control.trajectories import Hold, check_condition_14, make_trajectory
from ..errors import BusError, ControlFault, OmrError
from ..logs.layout import SUMMARY_METADATA, event_record, frames_received, frames_sent, metadata_record, run_metadata
from ..logs.logger import LogClient
from ..metrics.runstats import RunStats
from ..realtime import setup as rt
from ..realtime.clocks import Every, LockstepClock, RealtimeClock
from .hardware import RX, OdriveAxes
from .loop import Loop
from .phases import Arming, Fresh, Running, Starting
from .safety import SafetyMonitor
from .sdnotify import Notifier

EXIT_OK, EXIT_FAULT = 0, 3
PRE_RUN_PERIOD_S = 0.005  # the loop's period while starting and arming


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
        d, traj = config.daemon, config.trajectory
        self.period = 1.0 / d.rate_hz
        self.kind = options.controller or config.controller.kind
        self.trajectory_name = options.trajectory or traj.name
        trajectory = make_trajectory(traj, self.trajectory_name, config.controller)
        # Proposition 2 needs (14) over the whole reference: refuse before any frame is sent
        check_condition_14(trajectory, config.controller, traj.duration_s)
        self.reference = Hold(trajectory, traj.duration_s)
        run_for = options.duration_s
        if traj.at_end == "stop":
            run_for = traj.duration_s if run_for is None else min(run_for, traj.duration_s)
        self.run_for = run_for  # None: until SIGTERM (hold the last pose)
        model = RobotModel.from_config(config.robot)
        self.step = ControlStep(WheelOdometry(model, config.simulation.initial_pose),
                                make_controller(self.kind, model, config.controller), d.torque_limit_nm)
        self.monitor = SafetyMonitor.from_config(config, options.lockstep)
        self.stats = RunStats(self.kind, self.trajectory_name, self.period,
                              config.controller.lower_bounds, config.controller.upper_bounds)
        self.outcome = Outcome()
        self.stop_requested: str | None = None
        self.state = "STARTING"
        self.log: LogClient | None = None
        self.hw: OdriveAxes | None = None
        self.t0_wall = time.time()
        self.running: Running | None = None
        self.log_failed_at: float | None = None
        self.warnings: list[str] = list(config.warnings)
        self._watchdog = Every(self.notifier.watchdog_interval_s)  # systemd's WatchdogSec / 2
        self._status = Every(config.daemon.status_interval_s)

    # -- events, logging, systemd --------------------------------------------------------

    def event(self, level: str, name: str, detail: str = "") -> None:
        if self.log is not None:
            self.log.add(event_record(time.time_ns(), time.time() - self.t0_wall, level, name, detail))
            self.log.flush()

    def _tap(self, direction: int, records: list, stamp) -> None:
        if self.log is not None:
            self.log.add(frames_received(records) if direction == RX else frames_sent(records, stamp))

    def _transition(self, state: str, detail: str = "") -> None:
        self.state = state
        self.event("info", state.lower(), detail)
        self.notifier.status(f"{state}{': ' + detail if detail else ''}")

    def _housekeeping(self, now: float) -> None:
        """After every tick of every phase: log hand-over, systemd watchdog and status."""
        log = self.log
        if log is not None:
            log.flush()
            if log.failed and self.log_failed_at is None:
                self._log_failed()
        if self._watchdog.due(now):
            self.notifier.watchdog()
        if self._status.due(now) and self.state == "RUNNING":
            self.notifier.status(f"RUNNING t={self.running.t:.1f}s ticks={self.stats.ticks} "
                                 f"misses={self.stats.deadline_misses}")

    def _log_failed(self) -> None:
        """The logger is gone (disk full, or it died): go on controlling, or stop, per config."""
        self.log_failed_at = self.running.t if self.running else 0.0  # the log itself cannot say it any more
        if self.config.logging.on_failure == "stop":
            self.stop_requested = "logging failed"

    def _install_signals(self):
        def request_stop(signum, frame):
            self.stop_requested = signal.Signals(signum).name

        return {s: signal.signal(s, request_stop) for s in (signal.SIGTERM, signal.SIGINT)}

    # -- the whole run ---------------------------------------------------------------------

    def run(self) -> dict:
        cfg, d = self.config, self.config.daemon
        interface = self.options.interface or cfg.can.interface
        channel = self.options.channel or cfg.can.channel
        mode = "lockstep" if self.options.lockstep else "realtime"
        previous = self._install_signals()
        try:
            if cfg.logging.enabled:
                # fork the logger before the bus exists (it holds no bus sockets) and before
                # the real-time set-up (it must not inherit SCHED_FIFO or the loop's CPU)
                info = run_metadata(self.kind, self.trajectory_name, self.period, cfg.controller.lower_bounds,
                                    cfg.controller.upper_bounds, mode)
                lg = cfg.logging
                self.log = LogClient(lg.folder, self.options.log, cfg.source, cfg.text, lg.chunk_interval_s,
                                     lg.rotate_bytes, lg.rotate_s, info, loop_cpus=d.cpu_affinity)
            self.warnings += rt.set_up(d.timer_slack_ns, d.cpu_affinity, d.lock_memory, d.sched_fifo_priority)
            for warning in self.warnings:
                self.event("warning", "realtime" if warning not in cfg.warnings else "config", warning)
            bus = open_bus(interface, channel, cfg.can.bitrate)
            try:
                self._run_phases(bus, interface, channel)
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
            summary = self.summary(interface, channel, mode)
            if self.log is not None:
                self.log.add(metadata_record(SUMMARY_METADATA, {"json": json.dumps(summary)}))
                self.log.close()
            self.notifier.close()
        return summary

    def _run_phases(self, bus, interface: str, channel: str) -> None:
        cfg, d, lockstep = self.config, self.config.daemon, self.options.lockstep
        stopping = lambda: self.stop_requested is not None  # noqa: E731
        lockstep_clock = LockstepClock(self.period, ready=lambda: False, pump=lambda timeout: None,
                                       timeout_s=d.lockstep_timeout_s, stop=stopping,
                                       timeout_message=f"lockstep: no encoder estimates for {d.lockstep_timeout_s:.1f} s")
        # lockstep runs the component on simulated time: the estimates' spacing is the step
        clock = (lambda: lockstep_clock.sim_time) if lockstep else time.monotonic
        self.hw = hw = OdriveAxes.from_config(bus, cfg, tap=self._tap, clock=clock, lockstep=lockstep)
        self.event("info", "starting", f"bus {interface}:{channel}, controller {self.kind}, "
                                       f"trajectory {self.trajectory_name}, "
                                       f"{'lockstep' if lockstep else f'{d.rate_hz:g} Hz'}")
        loop = Loop(hw.read, self._housekeeping, stopping)
        pre_run = RealtimeClock(PRE_RUN_PERIOD_S, stop=stopping)
        if not loop.run(Starting(hw, d.startup_timeout_s), pre_run):
            return self._stop(f"{self.stop_requested} while starting")
        self._transition("ARMING")
        try:
            if not loop.run(Arming(hw, d.arming_timeout_s, feed=not lockstep), pre_run):
                return self._stop(f"{self.stop_requested} while arming")
            self._transition("RUNNING", f"{self.kind} on {self.trajectory_name}")
            self.notifier.ready(f"RUNNING {self.kind} on {self.trajectory_name}")
            if d.freeze_gc:
                rt.freeze_garbage_collection()
            if lockstep:
                lockstep_clock.ready, lockstep_clock.pump = _NewEstimates(hw), hw.wait
                hw.request_encoders()
                control_clock = lockstep_clock
            else:
                if not loop.run(Fresh(hw, d.max_encoder_age_s), pre_run):
                    return self._stop(self.stop_requested)
                control_clock = RealtimeClock(self.period, d.spin_s, poll=hw.read, stop=stopping)
            self.running = Running(hw, self.monitor, self.step, self.reference, self.stats, self.log, self.period,
                                   self.run_for)
            loop.run(self.running, control_clock)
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

    # -- the summary -------------------------------------------------------------------------

    def summary(self, interface: str, channel: str, mode: str) -> dict:
        hw = self.hw
        if hw is not None:
            self.stats.frames.update(rx=hw.rx, tx=hw.tx, invalid=hw.invalid, dropped=hw.frames_dropped,
                                     foreign=hw.foreign, inconsistent=hw.inconsistent)
        return self.stats.result(
            log=str(self.log.first_path) if self.log else None,
            log_dropped_batches=self.log.dropped_batches if self.log else 0,
            bus=f"{interface}:{channel}",
            mode=mode,
            state=self.state,
            exit_reason=self.outcome.exit_reason,
            exit_code=self.outcome.exit_code,
            warnings=self.warnings,
            bitrate=self.config.can.bitrate,
            stale_ticks=self.monitor.stale_ticks,
            log_failed_at_s=self.log_failed_at,
        )


class _NewEstimates:
    """Lockstep's tick condition: every axis has a new estimate since the last tick."""

    def __init__(self, hw: OdriveAxes):
        self.hw = hw
        self.seen = hw.encoder_counts()

    def __call__(self) -> bool:
        counts = self.hw.encoder_counts()
        if any(c == s for c, s in zip(counts, self.seen)):
            return False
        self.seen = counts
        return True
