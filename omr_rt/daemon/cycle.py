"""One armed period of the daemon: ARMING -> FRESH -> RUNNING -> a stop, and its ``finally``.

From the first arming frame on, every way out of :meth:`ArmingCycle.run` but a
hard kill passes through its ``finally``, which sends zero torque to every axis,
then IDLE, frame by frame, retried for ``[daemon] safe_stop_retry_s``: the only
place that sends them. How it got there decides what comes after:

- a controlled stop (a signal, the end of the reference or of ``--duration``, a
  logging failure with ``on_failure = "stop"``, ``disarm``): the reference
  decelerated to rest first; then the daemon ends, or (disarm) waits disarmed;
- an immediate stop: a FAULT (plus Estop with ``estop_on_fault``, or always for
  the ``estop`` command), after which it ends with exit 3 or, with ``on_fault =
  "latch"``, waits with the FAULT latched; a bus error or a bug (exit 1); a
  second signal during a controlled stop, or the stop timing out.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass

from ..errors import ControlFault, OmrError
from ..realtime import setup as rt
from ..realtime.clocks import RealtimeClock
from ..realtime.phaselock import PhaseLockedClock
from .phases import Arming, Fresh
from .running import Running

EXIT_OK, EXIT_FAULT = 0, 3


@dataclass
class Outcome:
    exit_code: int = EXIT_OK
    exit_reason: str = ""


@dataclass
class StopReport:
    """How an armed period ended: ``kind`` controlled (to rest) or immediate; ``unsent``: nodes that
    got no zero torque and IDLE within ``safe_stop_retry_s``."""

    kind: str
    reason: str
    duration_s: float = 0.0  # of the controlled deceleration, to rest
    unsent: list | None = None


class ArmingCycle:
    def __init__(self, daemon, first: bool):
        self.daemon, self.first = daemon, first
        self.running: Running | None = None
        self.fault: str | None = None  # a FAULT that ended it

    def run(self) -> str:
        """The armed period; what follows: "exit", "disarmed" or "latched"."""
        daemon = self.daemon
        d, hw = daemon.config.daemon, daemon.hw
        requested = lambda: daemon.stop_requested is not None  # noqa: E731
        kind, estop, after = "immediate", False, "exit"
        try:
            daemon.transition("ARMING")
            if not daemon.loop.run(Arming(hw, d.arming_timeout_s, feed=not daemon.options.lockstep),
                                   daemon.pre_run, requested) or \
                    (not daemon.options.lockstep and not daemon.loop.run(Fresh(hw, d.max_encoder_age_s),
                                                                         daemon.pre_run, requested)):
                daemon.outcome = Outcome(EXIT_OK, f"stopped: {daemon.stop_requested} while arming")
                return after
            self.running = running = self._running()
            daemon.transition("RUNNING", f"{daemon.kind} on {running.motion.source}")
            if self.first:
                daemon.notifier.ready(f"RUNNING {daemon.kind} on {daemon.trajectory_name}")
                if d.freeze_gc:
                    rt.freeze_garbage_collection()
            at_rest = daemon.loop.run(running, self._control_clock(), daemon.stop_now)
            reason = running.stop_reason or daemon.stop_requested
            if at_rest and not running.stop_timed_out:
                kind = "controlled"
                daemon.outcome = Outcome(EXIT_OK, f"stopped: {reason}")
                after = "disarmed" if reason == "disarm" else "exit"
            elif running.stop_timed_out:
                daemon.outcome = Outcome(EXIT_OK, f"stopped: {reason}; not at rest after {d.stop_timeout_s:g} s, "
                                                  "stopped at once")
            else:
                daemon.outcome = Outcome(EXIT_OK, f"stopped: {reason}; stopped at once on {daemon.stop_requests[-1]}")
        except ControlFault as exc:
            estop = d.estop_on_fault or bool(self.running and self.running.estop)
            self.fault = str(exc)
            daemon.state = "FAULT"
            daemon.event("fault", "fault", str(exc))
            daemon.outcome = Outcome(EXIT_FAULT, f"fault: {exc}")
            after = "latched" if d.on_fault == "latch" else "exit"
        except OmrError as exc:  # a bus error outside the control ticks (their sends are retried)
            estop = d.estop_on_fault
            daemon.state = "ERROR"
            daemon.event("fault", "error", str(exc))
            daemon.outcome = Outcome(exc.exit_code, f"error: {exc}")
        except Exception as exc:  # a bug: the wheels still get their stop, then the traceback is logged
            estop = d.estop_on_fault
            daemon.state = "ERROR"
            daemon.event("fault", "bug", "".join(traceback.format_exception(exc)).strip())
            daemon.outcome = Outcome(1, f"error: internal error: {type(exc).__name__}: {exc}")
        finally:
            after = self._safe_stop(kind, estop, after)
        return after

    def _running(self) -> Running:
        daemon = self.daemon
        d, cfg = daemon.config.daemon, daemon.config
        motion = daemon.references.motion(daemon.period, daemon.step.odometry.pose)  # holds where it armed
        if self.first:
            daemon.references.begin(motion)
        return Running(daemon._crew(), motion, daemon.period, daemon.options.duration_s if self.first else None,
                       cfg.trajectory.at_end == "stop", cfg.commands.timeout_s, d.rest_velocity, d.stop_timeout_s,
                       lambda: daemon.stop_requested)

    def _control_clock(self):
        daemon, hw, d = self.daemon, self.daemon.hw, self.daemon.config.daemon
        if daemon.options.lockstep:
            clock = daemon.lockstep_clock
            clock.ready, clock.pump = _NewEstimates(hw), hw.wait
            hw.request_encoders()
            return clock
        if d.tick == "phase_locked":
            fresh = _NewEstimates(hw)

            def newest():  # the last node's newest estimate, from bus time to the monotonic clock
                stamp = hw.newest_estimates()
                return stamp - (time.time() - time.monotonic()) if stamp > 0 else None

            def arrival():
                return newest() if fresh() else None

            def said(locked: bool) -> None:
                daemon.event("info" if locked else "warning", "tick",
                             f"locked to the boards' encoder phase ({d.phase_guard_s * 1e6:.0f} us after the last "
                             "node's estimate)" if locked else
                             "the boards' estimates have no stable phase: ticking at a fixed period")

            return PhaseLockedClock(daemon.period, arrival, guard_s=d.phase_guard_s, spin_s=d.spin_s, poll=hw.read,
                                    stop=daemon.stop_now, on_lock=said, fresh=fresh.ready, max_wait_s=d.phase_wait_s,
                                    last_arrival=newest)
        return RealtimeClock(daemon.period, d.spin_s, poll=hw.read, stop=daemon.stop_now, align=True)

    def _safe_stop(self, kind: str, estop: bool, after: str) -> str:
        """Zero torque and IDLE to every axis (the only place that sends them); what follows."""
        daemon, running = self.daemon, self.running
        reason = daemon.outcome.exit_reason.split(": ", 1)[-1]
        if kind == "immediate" and daemon.state not in ("FAULT", "ERROR"):
            daemon.transition("STOPPING", reason)
        unsent = daemon.hw.safe_stop(daemon.config.daemon.safe_stop_retry_s, estop)
        if daemon.state not in ("FAULT", "ERROR"):
            daemon.state = "FINISHED" if after == "exit" else "DISARMED"
        duration = (running.t - running.stop_began) if running and running.stop_began is not None else 0.0
        daemon.stop = StopReport(kind, reason, round(max(0.0, duration), 6), unsent)
        if unsent:
            detail = f"no zero torque and IDLE confirmed for node(s) {unsent}: {daemon.hw.last_send_error}"
            daemon.event("fault", "stop-failed", detail)
            daemon.state, self.fault = "FAULT", detail
            daemon.outcome = Outcome(EXIT_FAULT, f"fault: {detail}")
            return "exit"
        daemon.event("info", "stopped", f"{kind} stop: zero torque and IDLE sent to every axis")
        return after


class _NewEstimates:
    """Lockstep's tick condition: every axis has a new estimate since the last tick."""

    def __init__(self, hw):
        self.hw = hw
        self.seen = hw.encoder_counts()

    def ready(self) -> bool:
        """As a call, but without taking the new estimates as seen."""
        return not any(c == s for c, s in zip(self.hw.encoder_counts(), self.seen))

    def __call__(self) -> bool:
        counts = self.hw.encoder_counts()
        if any(c == s for c, s in zip(counts, self.seen)):
            return False
        self.seen = counts
        return True
