"""Fixed against phase-locked ticks: the data age of every tick and the tracking it gives.

The daemon runs the daisy with the paper's experimental gains (config/experiment.toml) for
60 s against firmware-sim whose own 1 ms clock starts at a set phase against the host's
(0.1, 0.5 and 0.9 ms) and drifts 100 ppm (the phase moves a full period every 10 s), with
tick = "fixed" and with tick = "phase_locked". Data age: from an estimate's bus time to the
send of the torques computed from it, per tick, p50 and p99 (target: phase-locked p99 <= 150 us
at every phase). RMS tracking error after the shaped approach (t > 8 s), per policy.
"""

from __future__ import annotations

import numpy as np

from omr_rt.logs.reader import McapLog

from .common import Row, private_localcan
from .daemon import daemon_run

SECONDS = 60.0
PHASES_MS = (0.1, 0.5, 0.9)


def _run(policy: str, phase_ms: float) -> dict:
    extra = (f"[daemon]\ntick = \"{policy}\"\n[firmware_sim]\nphase_s = {phase_ms * 1e-3}\n"
             "clock_drift_ppm = 100.0\n")
    return daemon_run(SECONDS, True, f"bench-{policy}-{phase_ms}", extra=extra, base="experiment.toml")


def rms_error(log: str, after_s: float = 8.0) -> np.ndarray:
    errors = [np.subtract(m["q"], m["q_d"]) for _, _, m in McapLog(log).messages(topics=["/omr/state"])
              if m["t"] > after_s]
    return np.sqrt(np.mean(np.square(errors), axis=0)) if errors else np.full(3, np.nan)


def rows() -> list[Row]:
    private_localcan()
    out, rms = [], {"fixed": [], "phase_locked": []}
    for phase in PHASES_MS:
        runs = {policy: _run(policy, phase) for policy in ("phase_locked", "fixed")}
        locked, fixed = runs["phase_locked"], runs["fixed"]
        out += [Row(f"data age p50, board phase {phase} ms, 100 ppm [us]", locked["data_age_us"]["p50"],
                    fixed["data_age_us"]["p50"], "tick = fixed", "-"),
                Row(f"data age p99, board phase {phase} ms, 100 ppm [us]", locked["data_age_us"]["p99"],
                    fixed["data_age_us"]["p99"], "tick = fixed", "<= 150")]
        for policy, run in runs.items():
            rms[policy].append(rms_error(run["log"]))
    locked, fixed = np.mean(rms["phase_locked"], axis=0), np.mean(rms["fixed"], axis=0)
    for axis, name, unit in ((0, "x", "mm"), (1, "y", "mm"), (2, "phi", "mrad")):
        out.append(Row(f"RMS tracking error {name}, experiment gains [{unit}]", float(locked[axis] * 1e3),
                       float(fixed[axis] * 1e3), "tick = fixed", "lower"))
    return out
