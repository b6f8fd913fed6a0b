"""The built-in real-time defaults against config/robot.toml's settings, 30 s each, logging on.

The defaults try SCHED_FIFO 50, mlockall, the loop on the last CPU and the sleep-then-spin,
as ros2_control's controller manager does; robot.toml asks for SCHED_FIFO 80 on CPU 1. As
root both should wake within 100 us (p99); without the privilege the defaults run with a warning.
"""

from __future__ import annotations

from .common import Row, private_localcan
from .daemon import ROBOT_TIMING, daemon_run, miss_percent

SECONDS = 30.0
# the defaults' real-time settings, with the bench's tolerant limits only (stalls of this VM)
DEFAULT_TIMING = """
[daemon]
max_encoder_age_s = 0.5
heartbeat_timeout_s = 1.0

[firmware_sim]
watchdog_timeout_s = 0.5
"""


def rows() -> list[Row]:
    private_localcan()
    defaults = daemon_run(SECONDS, True, "bench-defaults", timing=DEFAULT_TIMING)
    robot = daemon_run(SECONDS, True, "bench-robot", timing=ROBOT_TIMING)
    base = "config/robot.toml's settings"
    out = [Row(f"built-in defaults, {SECONDS:g} s: deadline misses [%]", miss_percent(defaults), miss_percent(robot),
               base, "<= 0.1"),
           Row("  wake-up lateness p99 [us]", defaults["wake_latency_us"]["p99"], robot["wake_latency_us"]["p99"], base,
               "<= 100 (as root)"),
           Row("  compute p99 [us]", defaults["compute_us"]["p99"], robot["compute_us"]["p99"], base, "<= 100")]
    if defaults["warnings"]:
        out.append(Row("  defaults' set-up warnings", len(defaults["warnings"]), None, "; ".join(defaults["warnings"]),
                       "-"))
    return out
