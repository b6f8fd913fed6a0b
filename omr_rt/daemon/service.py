"""The control daemon (``omr-rt run``): its resources, its lifecycle, its outcome.

It opens the logger process, sets up real time, opens the bus and the
hardware component, then runs the phases of :mod:`omr_rt.daemon.phases` on the
one loop of :mod:`omr_rt.daemon.loop`: the pre-run phases on a short fixed
period, the control phase on a fixed period at ``[daemon] rate_hz`` or, with
``lockstep``, on fresh estimates (paired with ``firmware-sim --lockstep``).

What it controls to: ``[daemon] on_start = "hold"`` holds the pose where it
armed (the origin of its odometry frame); ``"trajectory"`` (or ``--trajectory``)
runs the configured reference, placed at that pose (``[trajectory] frame``).

Every way out after the first arming frame, but a hard kill, ends in
:meth:`Daemon._armed`'s ``finally``: zero torque on every axis, then IDLE,
frame by frame, retried for ``safe_stop_retry_s``. Before that:

- a controlled stop (SIGTERM/SIGINT, the end of the reference, a logging
  failure with ``on_failure = "stop"``): the reference decelerates to rest and
  the controller tracks it; exit 0. A second signal, or the stop timing out,
  makes it immediate;
- an immediate stop: a FAULT (see :mod:`omr_rt.daemon.safety` and the phases;
  exit 3, latched: the unit does not restart on 3), a bus error (exit 1) or a
  bug (exit 1), plus Estop with ``estop_on_fault``.
"""

from __future__ import annotations

import gc
import json
import signal
import time
import traceback
from dataclasses import asdict, dataclass

from ..canbus.bus import open_bus
from ..config import Config
from ..control.controllers import make_controller
from ..control.estimation import WheelOdometry
from ..control.model import RobotModel
from ..control.step import ControlStep
from ..control.stopping import StopLimits
from ..control.trajectories import ConstantPose, Hold, Placed, check_condition_14, make_trajectory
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


@dataclass
class StopReport:
    """How the armed phase ended: ``kind`` controlled (to rest) or immediate; ``unsent``: nodes that
    got no zero torque and IDLE within ``safe_stop_retry_s``."""

    kind: str
    reason: str
    duration_s: float = 0.0  # of the controlled deceleration, to rest
    unsent: list | None = None


class Daemon:
    def __init__(self, config: Config, options: RunOptions, notifier: Notifier | None = None):
        self.config = config
        self.options = options
        self.notifier = notifier or Notifier()
        d, traj = config.daemon, config.trajectory
        self.period = 1.0 / d.rate_hz
        self.kind = options.controller or config.controller.kind
        origin = (0.0, 0.0, 0.0)  # where it arms: the origin of its odometry frame
        name = options.trajectory or traj.name
        trajectory = make_trajectory(traj, name)
        if traj.frame == "start":
            trajectory = Placed(trajectory, origin)
        # Proposition 2 needs (14) over the whole reference: refuse before any frame is sent,
        # also when the daemon only holds (the trajectory is what it would be asked to run)
        check_condition_14(trajectory, config.controller, traj.duration_s)
        if options.trajectory is not None or d.on_start == "trajectory":
            self.trajectory_name = name
            self.reference = Hold(trajectory, traj.duration_s)
            run_for = options.duration_s
            if traj.at_end == "stop":
                run_for = traj.duration_s if run_for is None else min(run_for, traj.duration_s)
        else:  # hold: nothing moves unless told to
            self.trajectory_name = "hold"
            self.reference = ConstantPose(origin)
            run_for = options.duration_s
        self.run_for = run_for  # None: until SIGTERM
        c = config.controller
        self.stop_limits = StopLimits(d.stop_deceleration, d.stop_jerk,
                                      tuple(lo + dl for lo, dl in zip(c.lower_bounds, c.delta)),
                                      tuple(hi - dl for hi, dl in zip(c.upper_bounds, c.delta)),
                                      d.rest_velocity, d.stop_timeout_s)
        model = RobotModel.from_config(config.robot)
        self.step = ControlStep(WheelOdometry(model),
                                make_controller(self.kind, model, config.controller), d.torque_limit_nm)
        self.monitor = SafetyMonitor.from_config(config, options.lockstep)
        self.stats = RunStats(self.kind, self.trajectory_name, self.period,
                              config.controller.lower_bounds, config.controller.upper_bounds)
        self.outcome = Outcome()
        self.stop_requests: list[str] = []  # signals and conditions, in order; the first is the reason
        self.stop: StopReport | None = None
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
            self.stop_requests.append("logging failed")

    def _install_signals(self):
        def request_stop(signum, frame):
            self.stop_requests.append(signal.Signals(signum).name)

        return {s: signal.signal(s, request_stop) for s in (signal.SIGTERM, signal.SIGINT)}

    @property
    def stop_requested(self) -> str | None:
        return self.stop_requests[0] if self.stop_requests else None

    def _stop_now(self) -> bool:
        """A second stop request while stopping: the stop becomes immediate."""
        return len(self.stop_requests) > 1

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
            gc.unfreeze()  # what the loop froze is collectable again (and freed before exit)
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
        requested = lambda: self.stop_requested is not None  # noqa: E731
        self.lockstep_clock = LockstepClock(
            self.period, ready=lambda: False, pump=lambda timeout: None, timeout_s=d.lockstep_timeout_s,
            stop=self._stop_now, timeout_message=f"lockstep: no encoder estimates for {d.lockstep_timeout_s:.1f} s")
        # lockstep runs the component on simulated time: the estimates' spacing is the step
        clock = (lambda: self.lockstep_clock.sim_time) if lockstep else time.monotonic
        self.hw = hw = OdriveAxes.from_config(bus, cfg, tap=self._tap, clock=clock, lockstep=lockstep)
        self.event("info", "starting", f"bus {interface}:{channel}, controller {self.kind}, "
                                       f"reference {self.trajectory_name}, "
                                       f"{'lockstep' if lockstep else f'{d.rate_hz:g} Hz'}")
        self.loop = Loop(hw.read, self._housekeeping)
        self.pre_run = RealtimeClock(PRE_RUN_PERIOD_S, stop=requested)
        if not self.loop.run(Starting(hw, d.startup_timeout_s), self.pre_run, requested):
            self.outcome = Outcome(EXIT_OK, f"stopped: {self.stop_requested} while starting")
            self.state = "FINISHED"
            return
        self._armed()

    def _armed(self) -> None:
        """From the first arming frame on: every way out of here (but a hard kill) ends in this
        ``finally``, which sends zero torque to every axis, then IDLE."""
        d, hw, requested = self.config.daemon, self.hw, lambda: self.stop_requested is not None
        kind, estop = "immediate", False
        try:
            self._transition("ARMING")
            if not self.loop.run(Arming(hw, d.arming_timeout_s, feed=not self.options.lockstep), self.pre_run,
                                 requested):
                self.outcome = Outcome(EXIT_OK, f"stopped: {self.stop_requested} while arming")
                return
            if not self.options.lockstep and not self.loop.run(Fresh(hw, d.max_encoder_age_s), self.pre_run,
                                                               requested):
                self.outcome = Outcome(EXIT_OK, f"stopped: {self.stop_requested} while arming")
                return
            self._transition("RUNNING", f"{self.kind} on {self.trajectory_name}")
            self.notifier.ready(f"RUNNING {self.kind} on {self.trajectory_name}")
            if d.freeze_gc:
                rt.freeze_garbage_collection()
            self.running = running = Running(hw, self.monitor, self.step, self.reference, self.stats, self.log,
                                             self.period, self.run_for, self.stop_limits,
                                             lambda: self.stop_requested,
                                             lambda reason: self._transition("STOPPING", reason), self.event)
            at_rest = self.loop.run(running, self._control_clock(), self._stop_now)
            reason = running.stop_reason or self.stop_requested
            if at_rest and not running.stop_timed_out:
                kind = "controlled"
                self.outcome = Outcome(EXIT_OK, f"stopped: {reason}")
            elif running.stop_timed_out:
                self.outcome = Outcome(EXIT_OK, f"stopped: {reason}; not at rest after {d.stop_timeout_s:g} s, "
                                                "stopped at once")
            else:
                self.outcome = Outcome(EXIT_OK, f"stopped: {reason}; stopped at once on {self.stop_requests[-1]}")
        except ControlFault as exc:
            estop = d.estop_on_fault
            self.state = "FAULT"
            self.event("fault", "fault", str(exc))
            self.outcome = Outcome(EXIT_FAULT, f"fault: {exc}")
        except OmrError as exc:  # a bus error outside the control ticks (their sends are retried)
            estop = d.estop_on_fault
            self.state = "ERROR"
            self.event("fault", "error", str(exc))
            self.outcome = Outcome(exc.exit_code, f"error: {exc}")
        except Exception as exc:  # a bug: the wheels still get their stop, then the traceback is logged
            estop = d.estop_on_fault
            self.state = "ERROR"
            self.event("fault", "bug", "".join(traceback.format_exception(exc)).strip())
            self.outcome = Outcome(1, f"error: internal error: {type(exc).__name__}: {exc}")
        finally:
            self._safe_stop(kind, estop)

    def _control_clock(self):
        hw = self.hw
        if self.options.lockstep:
            clock = self.lockstep_clock
            clock.ready, clock.pump = _NewEstimates(hw), hw.wait
            hw.request_encoders()
            return clock
        return RealtimeClock(self.period, self.config.daemon.spin_s, poll=hw.read, stop=self._stop_now)

    def _safe_stop(self, kind: str, estop: bool) -> None:
        """Zero torque and IDLE to every axis (the only place that sends them)."""
        running = self.running
        reason = self.outcome.exit_reason.split(": ", 1)[-1]
        if kind == "immediate" and self.state not in ("FAULT", "ERROR"):
            self._transition("STOPPING", reason)
        if self.state not in ("FAULT", "ERROR"):
            self.state = "FINISHED"
        unsent = self.hw.safe_stop(self.config.daemon.safe_stop_retry_s, estop)
        duration = (running.t - running.stop_began) if running and running.stop_began is not None else 0.0
        self.stop = StopReport(kind, reason, round(max(0.0, duration), 6), unsent)
        if unsent:
            detail = f"no zero torque and IDLE confirmed for node(s) {unsent}: {self.hw.last_send_error}"
            self.event("fault", "stop-failed", detail)
            self.state = "FAULT"
            self.outcome = Outcome(EXIT_FAULT, f"fault: {detail}")
        else:
            self.event("info", "stopped", f"{kind} stop: zero torque and IDLE sent to every axis")

    # -- the summary -------------------------------------------------------------------------

    def summary(self, interface: str, channel: str, mode: str) -> dict:
        hw = self.hw
        if hw is not None:
            self.stats.frames.update(rx=hw.rx, tx=hw.tx, invalid=hw.invalid, dropped=hw.frames_dropped,
                                     foreign=hw.foreign, inconsistent=hw.inconsistent, send_errors=hw.send_errors)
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
            stop=asdict(self.stop) if self.stop else None,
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
