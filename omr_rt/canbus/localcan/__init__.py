"""``localcan``: a CAN bus shared by processes, for kernels without SocketCAN.

Registered with python-can as ``interface="localcan"``.
"""

from .bus import LocalCanBus, bus_directory

__all__ = ["LocalCanBus", "bus_directory"]
