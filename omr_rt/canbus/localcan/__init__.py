"""``localcan``: a CAN bus shared by processes, for kernels without SocketCAN.

Registered with python-can as ``interface="localcan"``. Two layers: ``ring``
is the wire (frame slots in a shared file; no python-can), ``bus`` the
python-can interface on it (members, wake-ups, filters, messages).
"""

from .bus import LocalCanBus, bus_directory

__all__ = ["LocalCanBus", "bus_directory"]
