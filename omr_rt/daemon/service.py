"""The control daemon (``omr-rt run``): its resources, its lifecycle, its outcome.

It forks the logger and the command server, sets up real time, opens the bus
and the hardware component, then runs the phases on the one loop of
:mod:`omr_rt.daemon.loop`: STARTING (:mod:`~omr_rt.daemon.phases`), then arming
cycles (:mod:`~omr_rt.daemon.cycle`) for as long as it runs. The pre-run and
idle phases tick on a short fixed period, control on ``[daemon] rate_hz`` or,
with ``lockstep``, on fresh estimates (paired with ``firmware-sim --lockstep``).

Once armed it does ``[daemon] on_start``: ``"hold"`` holds the pose where it
armed (the origin of its odometry frame), ``"trajectory"`` (or ``--trajectory``)
runs the configured reference; then what commands say. It ends on SIGTERM or
SIGINT (exit 0), at the end of the reference with ``at_end = "stop"`` or of
``--duration`` (exit 0), on a logging failure with ``on_failure = "stop"``
(exit 0), on a FAULT (exit 3, latched: the unit does not restart on 3; with
``on_fault = "latch"`` it stays up, disarmed, until ``clear-fault``), on a bus
error or a bug (exit 1). Every armed period ends in zero torque then IDLE.
"""

from __future__ import annotations

import gc
import json
import signal
import time
from dataclasses import asdict, dataclass

from ..boards.endpoints import load_endpoints
from ..boards.preflight import PreflightError
from ..boards.watch import BoardWatch
from ..canbus.bus import open_bus
from ..config import Config
from ..control.controllers import make_controller
from ..control.estimation import WheelOdometry
from ..control.model import RobotModel
from ..control.step import ControlStep
from ..errors import ControlFault, OmrError
from ..logs.layout import SUMMARY_METADATA, event_record, frames_received, frames_sent, metadata_record, run_metadata
from ..logs.logger import LogClient, logger_outcome
from ..live.process import LiveProcess
from ..metrics.runstats import RunStats
from ..realtime import setup as rt
from ..realtime.setup import background_cpus
from ..realtime.clocks import Every, LockstepClock, RealtimeClock
from .boardcheck import check_before_arming
from .commandlink import CommandLink
from .cycle import EXIT_FAULT, EXIT_OK, ArmingCycle, Outcome, StopReport
from .hardware import RX, OdriveAxes
from .loop import Loop
from .phases import Starting
from ..commands.references import References
from .running import Crew, Idle, resting_status
from .safety import SafetyMonitor
from .sdnotify import Notifier

PRE_RUN_PERIOD_S = 0.005  # the loop's period while starting, arming and disarmed


@dataclass
class RunOptions:
    controller: str | None = None
    trajectory: str | None = None
    duration_s: float | None = None
    lockstep: bool = False
    interface: str | None = None
    channel: str | None = None
    log: str | None = None  # explicit file; default: [logging] folder, named by start time


class Daemon:
    def __init__(self, config: Config, options: RunOptions, notifier: Notifier | None = None):
        self.config = config
        self.options = options
        self.notifier = notifier or Notifier()
        d = config.daemon
        self.period = 1.0 / d.rate_hz
        self.kind = options.controller or config.controller.kind
        # the references it may follow, checked now: a bad one is refused before any frame is sent
        self.references = References(config, options.trajectory)
        self.trajectory_name = self.references.start_name
        model = RobotModel.from_config(config.robot)
        self.step = ControlStep(WheelOdometry(model), make_controller(self.kind, model, config.controller),
                                d.torque_limit_nm)
        self.monitor = SafetyMonitor.from_config(config, options.lockstep)
        self.stats = RunStats(self.kind, self.trajectory_name, self.period,
                              config.controller.lower_bounds, config.controller.upper_bounds)
        self.outcome = Outcome()
        self.stop_requests: list[str] = []  # signals and conditions, in order; the first is the reason
        self.stop: StopReport | None = None
        self.state = "STARTING"
        self.log: LogClient | None = None
        self.link: CommandLink | None = None
        self.live: LiveProcess | None = None
        self.hw: OdriveAxes | None = None
        self.t0_wall = time.time()
        self.cycle: ArmingCycle | None = None  # the present (or last) armed period
        self.idle: Idle | None = None
        self.log_failed_at: float | None = None
        self.warnings: list[str] = list(config.warnings)
        self._watchdog = Every(self.notifier.watchdog_interval_s)  # systemd's WatchdogSec / 2
        self._status = Every(d.status_interval_s)
        self._status_to_server = Every(1.0 / config.commands.status_rate_hz)
        # the boards: their endpoints file (a bad one is refused before any frame is sent), the
        # telemetry watch and the pre-flight's lines (omr_rt.boards)
        self.endpoints = load_endpoints(config.boards.endpoints_json, config.source) \
            if config.boards.endpoints_json else None
        self.watch: BoardWatch | None = None
        self.preflight_lines: list = []

    # -- events, logging, systemd, the command server --------------------------------------

    def event(self, level: str, name: str, detail: str = "") -> None:
        if self.log is not None:
            self.log.add(event_record(time.time_ns(), time.time() - self.t0_wall, level, name, detail))
            self.log.flush()

    def _tap(self, direction: int, records: list, stamp) -> None:
        if self.log is not None:
            self.log.add(frames_received(records) if direction == RX else frames_sent(records, stamp))

    def transition(self, state: str, detail: str = "") -> None:
        self.state = state
        self.event("info", state.lower(), detail)
        self.notifier.status(f"{state}{': ' + detail if detail else ''}")

    def _housekeeping(self, now: float) -> None:
        """After every tick of every phase: log hand-over, systemd watchdog and status, the
        command server's view of the state."""
        log = self.log
        if log is not None:
            log.flush()
            if log.failed and self.log_failed_at is None:
                self._log_failed()
        if self.watch is not None:
            self.watch.housekeeping(now)  # telemetry requests, log records and the [safety] limits
        if self._watchdog.due(now):
            self.notifier.watchdog()
        running = self.cycle.running if self.cycle else None
        if self._status.due(now) and self.state == "RUNNING" and running is not None:
            self.notifier.status(f"RUNNING {running.motion.source} t={running.t:.1f}s ticks={self.stats.ticks} "
                                 f"misses={self.stats.deadline_misses}")
        if self.link is not None and self._status_to_server.due(now):
            self.link.publish(self.status())

    def status(self):
        """The loop's state as the command server reports it."""
        if self.idle is not None:
            return self.idle.status()
        running = self.cycle.running if self.cycle else None
        if running is not None and self.state in ("RUNNING", "STOPPING"):
            return running.status(self.state)
        return resting_status(self._crew(), self.state)

    def _log_failed(self) -> None:
        """The logger is gone (disk full, or it died): go on controlling, or stop, per config."""
        running = self.cycle.running if self.cycle else None
        self.log_failed_at = running.t if running else 0.0  # the log itself cannot say it any more
        if self.config.logging.on_failure == "stop":
            self.stop_requests.append("logging failed")

    def _install_signals(self):
        def request_stop(signum, frame):
            self.stop_requests.append(signal.Signals(signum).name)

        return {s: signal.signal(s, request_stop) for s in (signal.SIGTERM, signal.SIGINT)}

    @property
    def stop_requested(self) -> str | None:
        return self.stop_requests[0] if self.stop_requests else None

    def stop_now(self) -> bool:
        """A second stop request while stopping: the stop becomes immediate."""
        return len(self.stop_requests) > 1

    def _crew(self) -> Crew:
        return Crew(self.hw, self.step, self.monitor, self.references, self.stats, self.log, self.link, self.event,
                    self.transition, self.t0_wall)

    # -- the whole run ---------------------------------------------------------------------------

    def run(self) -> dict:
        cfg, d = self.config, self.config.daemon
        interface = self.options.interface or cfg.can.interface
        channel = self.options.channel or cfg.can.channel
        mode = "lockstep" if self.options.lockstep else "realtime"
        previous = self._install_signals()
        try:
            # fork the logger and the command server before the bus exists (they hold no bus
            # sockets) and before the real-time set-up (they must not inherit SCHED_FIFO or the CPU)
            if cfg.live.enabled:  # first: the logger forked next takes its end of the socket
                self.live = LiveProcess(cfg, background_cpus(d.cpu_affinity))
            if cfg.logging.enabled:
                info = run_metadata(self.kind, self.trajectory_name, self.period, cfg.controller.lower_bounds,
                                    cfg.controller.upper_bounds, mode)
                lg = cfg.logging
                self.log = LogClient(lg.folder, self.options.log, cfg.source, cfg.text, lg.chunk_interval_s,
                                     lg.rotate_bytes, lg.rotate_s, info, loop_cpus=d.cpu_affinity, encoding=lg.encoding,
                                     keep_bytes=lg.keep_bytes, keep_days=lg.keep_days,
                                     blocking=self.options.lockstep,  # lockstep waits for the logger, never drops
                                     tee=self.live.logger_end if self.live else None)
                if self.live is not None:
                    self.live.logger_end = None  # the logger's now
                    self.event("info", "live", f"serving on {cfg.live.host}:{cfg.live.port}")
            if cfg.commands.enabled:
                self.link = CommandLink(cfg, background_cpus(d.cpu_affinity))
                self.event("info", "commands", f"listening on {self.link.path}")
            self.warnings += rt.set_up(d.timer_slack_ns, d.cpu_affinity, d.lock_memory, d.sched_fifo_priority)
            for warning in self.warnings:
                self.event("warning", "realtime" if warning not in cfg.warnings else "config", warning)
            bus = open_bus(interface, channel, cfg.can.bitrate)
            try:
                self._run_phases(bus, interface, channel)
            finally:
                bus.shutdown()
        except PreflightError as exc:  # nothing armed: the boards are not fit (exit 2)
            self.state = "REFUSED"
            self.outcome = Outcome(exc.exit_code, f"refused: {exc}")
            self.event("fault", "refused", str(exc))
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
            if self.link is not None:
                self.link.close()
            if self.log is not None:
                self.log.add(metadata_record(SUMMARY_METADATA, {"json": json.dumps(summary)}))
                line = logger_outcome(self.log.close(), summary["log"])
                if line:  # after the summary in the file: said where the person reads it
                    summary["warnings"] = [*summary["warnings"], line]
            if self.live is not None:
                self.live.close()  # it ends once the logger has closed its end
            self.notifier.close()
        return summary

    def _run_phases(self, bus, interface: str, channel: str) -> None:
        cfg, d, lockstep = self.config, self.config.daemon, self.options.lockstep
        requested = lambda: self.stop_requested is not None  # noqa: E731
        self.lockstep_clock = LockstepClock(
            self.period, ready=lambda: False, pump=lambda timeout: None, timeout_s=d.lockstep_timeout_s,
            stop=self.stop_now, timeout_message=f"lockstep: no encoder estimates for {d.lockstep_timeout_s:.1f} s")
        # lockstep runs the component on simulated time: the estimates' spacing is the step
        clock = (lambda: self.lockstep_clock.sim_time) if lockstep else time.monotonic
        self.hw = hw = OdriveAxes.from_config(bus, cfg, tap=self._tap, clock=clock, lockstep=lockstep)
        self.event("info", "starting", f"bus {interface}:{channel}, controller {self.kind}, "
                                       f"reference {self.trajectory_name}, "
                                       f"{'lockstep' if lockstep else f'{d.rate_hz:g} Hz'}")
        self.watch = BoardWatch(hw, cfg, self.event, self.notifier.status, self.stop_requests.append,
                                lambda: self.state in ("ARMING", "RUNNING"), self.log, self.t0_wall)
        self.loop = Loop(hw.read, self._housekeeping)
        self.pre_run = RealtimeClock(PRE_RUN_PERIOD_S, stop=requested)
        if not self.loop.run(Starting(hw, d.startup_timeout_s), self.pre_run, requested):
            self._finish(f"{self.stop_requested} while starting")
            return
        start = True
        while True:
            # the boards' pre-flight: "ok", "refused" (a re-arm only: it stays disarmed) or "stopped"
            checked = check_before_arming(self, first=start)
            if checked == "stopped":
                self._finish(f"{self.stop_requested} during the pre-flight check")
                return
            if checked == "ok":
                self.cycle = ArmingCycle(self, first=start)
                after = self.cycle.run()  # "exit", "disarmed" or "latched"
            else:
                after = "disarmed"
            start = False
            if self.watch.stops and self.outcome.exit_code == EXIT_OK and after == "exit":
                # a [safety] stop level: stopped under control, but stopped by the boards' state (exit 3)
                self.state, self.outcome = "FAULT", Outcome(EXIT_FAULT, self.outcome.exit_reason)
            if after == "exit" or self.stop_requested:
                break
            self.idle = Idle(self._crew(), self.cycle.fault if after == "latched" else None)
            if after == "disarmed":
                self.transition("DISARMED", "disarm")
            if not self.loop.run(self.idle, self.pre_run, requested) or not self.idle.arm:
                break
            self.idle = None
        if self.idle is not None:  # it ends disarmed, or with a FAULT latched
            fault = self.idle.fault
            self.state = "FAULT" if fault else "FINISHED"
            self.outcome = Outcome(EXIT_FAULT, f"fault: {fault}") if fault else \
                Outcome(EXIT_OK, f"stopped: {self.stop_requested} while disarmed")

    def _finish(self, reason: str) -> None:
        self.outcome = Outcome(EXIT_OK, f"stopped: {reason}")
        self.state = "FINISHED"

    # -- the summary -------------------------------------------------------------------------------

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
            commands=str(self.link.path) if self.link else None,
            preflight=[line.as_dict() for line in self.preflight_lines],
        )
