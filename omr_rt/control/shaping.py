"""The static nonlinearity f_i of eq. (11): a dead zone with smooth saturation.

f_i(qdot) = 1 below the lower bound, 0 inside the dead zone
[lower + Delta, upper - Delta], -1 above the upper bound, with raised-cosine
bands of width Delta in between.

The paper's first band is printed as (1 - cos(pi/Delta (qdot + lower - Delta)))/2,
which is not continuous at either end of the band. The form continuous at all
four breakpoints (1 at ``lower``, 0 at ``lower + Delta``, 0 at ``upper - Delta``,
-1 at ``upper``) is

    (1 - cos(pi/Delta (qdot - lower - Delta))) / 2   on [lower, lower + Delta),
    (-1 + cos(pi/Delta (qdot - upper + Delta))) / 2  on (upper - Delta, upper],

and with lower + Delta <= 0 <= upper - Delta it satisfies qdot f(qdot) <= 0,
the passivity property of Proposition 1. Real-time safe.
"""

from __future__ import annotations

import math


def shaping(qdot: float, lower: float, upper: float, delta: float) -> float:
    """f_i(qdot) of eq. (11), corrected; dimensionless, in [-1, 1]."""
    if qdot < lower:
        return 1.0
    if qdot < lower + delta:
        return 0.5 * (1.0 - math.cos(math.pi / delta * (qdot - lower - delta)))
    if qdot <= upper - delta:
        return 0.0
    if qdot <= upper:
        return 0.5 * (-1.0 + math.cos(math.pi / delta * (qdot - upper + delta)))
    return -1.0
