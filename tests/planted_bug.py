"""``omr-rt run`` with a bug planted in its control loop, for the exit-path tests only:

    python tests/planted_bug.py AT_S RUN_ARGS...

From control time AT_S on, the control tick raises ZeroDivisionError, as a bug in the loop would.
"""

import sys

from omr_rt.cli.main import main
from omr_rt.daemon import running

AT_S = float(sys.argv[1])
_tick = running.Running.tick


def tick(self, tick, t, now):
    if t >= AT_S:
        raise ZeroDivisionError("planted bug")
    return _tick(self, tick, t, now)


running.Running.tick = tick
sys.exit(main(["run", *sys.argv[2:]]))
