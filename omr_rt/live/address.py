"""Where the live server listens, and what a person is told about it.

``[HOST:]PORT`` as ``omr-rt run --live`` and ``replay --live`` take it
(``8765``, ``127.0.0.1:8765``, ``[::1]:8765``, ``0.0.0.0:8765``). Loopback is
the default; any other host gets :func:`warning`: the Foxglove WebSocket
protocol has no authentication, so whoever reaches the port sees the robot
(and, with ``accept_commands``, drives it). TLS comes from the SDK
(``[live] tls_cert``, ``tls_key``); an SSH tunnel to the loopback port is
the alternative.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

from ..errors import ConfigError

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765


def parse_address(text: str, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> tuple[str, int]:
    """(host, port) of ``[HOST:]PORT``; ``""`` keeps the given defaults."""
    if not text:
        return host, port
    if ":" in text:
        host, _, port_text = text.rpartition(":")
        host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
        if not host:
            raise ConfigError(f"--live {text}: no host before the colon (give PORT, or HOST:PORT)")
    else:
        port_text = text
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"--live {text}: the port must be a number, got {port_text!r}") from None
    if not 1 <= port <= 65535:
        raise ConfigError(f"--live {text}: the port must be in 1..65535")
    return host, port


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve anywhere


def warning(host: str, port: int, tls: bool) -> str | None:
    """The one line for a host other than loopback (None on loopback)."""
    if is_loopback(host):
        return None
    return (f"[live] serving on {host}:{port}, not loopback: the Foxglove WebSocket protocol has no "
            f"authentication, anyone who reaches this port can watch the robot (and drive it with "
            f"accept_commands){'; TLS is on, so the traffic is encrypted' if tls else '; encrypt it with [live] tls_cert and tls_key'}, "
            f"or keep 127.0.0.1 and tunnel: ssh -L {port}:127.0.0.1:{port} <robot>")


def read_tls(cert: str, key: str) -> tuple[bytes | None, bytes | None]:
    """The PEM certificate and key as the SDK takes them (None, None without TLS)."""
    if not cert:
        return None, None
    out = []
    for name, path in (("tls_cert", cert), ("tls_key", key)):
        try:
            out.append(Path(path).read_bytes())
        except OSError as exc:
            raise ConfigError(f"[live] {name}: cannot read {path}: {exc.strerror}") from exc
    return out[0], out[1]
