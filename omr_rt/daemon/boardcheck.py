"""The boards' pre-flight check before every ARMING, as the daemon runs it (a phase of its one loop).

:class:`~omr_rt.boards.preflight.Preflight` ticks on the daemon's pre-run
clock; its lines become events (what is wrong, and the evidence of a board's
last fault before arming clears it) and the summary's ``preflight``. A refusal
with ``[boards] preflight = "refuse"`` is a :class:`PreflightError` (exit 2,
nothing armed) before the first arming, and keeps a re-arming daemon
disarmed; with ``"warn"`` it is a warning.
"""

from __future__ import annotations

from ..boards.preflight import Preflight, PreflightError


def check_before_arming(daemon, first: bool) -> str:
    """"ok", "refused" (a re-arm only) or "stopped" (a stop was asked for meanwhile)."""
    cfg = daemon.config
    phase = Preflight(daemon.hw, cfg, daemon.endpoints, lockstep=daemon.options.lockstep)
    daemon.transition("PREFLIGHT", "checking the boards")
    if not daemon.loop.run(phase, daemon.pre_run, lambda: daemon.stop_requested is not None):
        return "stopped"
    daemon.preflight_lines = lines = phase.lines
    for line in lines:  # what is wrong, and the evidence of a board's last fault (before arming clears it)
        if line.verdict in ("warn", "refuse") or (line.verdict == "info" and line.check == "errors"):
            daemon.event("info" if line.verdict == "info" else "warning", f"preflight-{line.verdict}", line.text())
    counts = {v: sum(line.verdict == v for line in lines) for v in ("ok", "warn", "refuse")}
    daemon.event("info", "preflight-done", f"{counts['ok']} ok, {counts['warn']} warnings, {counts['refuse']} refused"
                 + ("" if daemon.endpoints else "; the settings not read (no [boards] endpoints_json)"))
    refused = phase.refused
    if not refused:
        return "ok"
    text = f"pre-flight: {refused[0].text()}" + (f" (and {len(refused) - 1} more)" if len(refused) > 1 else "")
    if cfg.boards.preflight == "warn":
        daemon.warnings.append(text)
        return "ok"
    if first:
        raise PreflightError(text)
    daemon.event("warning", "arm-refused", text)
    return "refused"
