"""Opening a python-can bus with one clear error, for any interface.

Everything that takes a bus takes python-can's interface and channel names:
socketcan/vcan0 on a robot, localcan/<name> where the kernel has no SocketCAN,
virtual inside one process, or any other python-can interface.
"""

from __future__ import annotations

import socket

import can

from ..errors import BusError


def open_bus(interface: str, channel: str, bitrate: int | None = None, **kwargs) -> can.BusABC:
    options = dict(kwargs)
    if bitrate and interface not in ("socketcan", "localcan", "virtual"):
        options["bitrate"] = bitrate  # socketcan takes its bitrate from `ip link`
    try:
        bus = can.Bus(interface=interface, channel=channel, **options)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        hint = ""
        if interface == "socketcan":
            hint = " (is the interface up? see `make vcan` in the README)"
        raise BusError(f"cannot open CAN bus {interface}:{channel}: {exc}{hint}") from exc
    if interface == "socketcan":
        _enlarge_receive_buffer(bus)
    return bus


SOCKETCAN_RCVBUF = 1 << 20  # ~ 4000 frames: rides out a stall of seconds at the demo's traffic


def _enlarge_receive_buffer(bus) -> None:
    """A full SocketCAN receive buffer drops frames silently; ask for a larger one
    (the kernel caps it at net.core.rmem_max unless we may force it)."""
    sock = getattr(bus, "socket", None)
    if sock is None:
        return
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, SOCKETCAN_RCVBUF)
            return
        except OSError:
            continue


def socketcan_available(channel: str = "vcan0") -> bool:
    """True when this host has SocketCAN and ``channel`` exists and is up."""
    try:
        with open(f"/sys/class/net/{channel}/operstate", encoding="ascii") as fh:
            state = fh.read().strip()
    except OSError:
        return False
    return state in ("up", "unknown")  # vcan reports "unknown" when up


def default_bus() -> tuple[str, str]:
    """socketcan on vcan0 when it is up, else localcan."""
    return ("socketcan", "vcan0") if socketcan_available("vcan0") else ("localcan", "omr")
