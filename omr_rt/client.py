"""A Python client of the daemon's command socket: what ``omr-rt send``, ``status`` and ``teleop`` use.

    from omr_rt.client import Client
    with Client("/run/omr-rt/cmd.sock") as robot:
        robot.goal(1.0, 0.5, 0.0)
        print(robot.status()["pose"])

Each call sends one request line of the wire format
(:mod:`omr_rt.commands.protocol`) and returns the answer's ``ok`` object, or
raises :class:`~omr_rt.commands.protocol.CommandError` with the daemon's one
line. A daemon that cannot be reached is a :class:`ClientError`.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

from .commands.protocol import CommandError
from .commands.server import socket_path
from .errors import OmrError


class ClientError(OmrError):
    """The daemon's command socket cannot be reached, or it did not answer."""


class Client:
    def __init__(self, path: str | Path, timeout_s: float = 2.0, source: str = "client"):
        self.path = Path(path)
        self.source = source
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout_s)
        try:
            self._sock.connect(str(self.path))
        except OSError as exc:
            self._sock.close()
            raise ClientError(f"cannot reach the daemon at {self.path}: {exc.strerror or exc} "
                              "(is `omr-rt run` running with [commands] enabled?)") from None
        self._buffer = b""

    @classmethod
    def from_config(cls, config, **kwargs) -> "Client":
        """The socket of a config's [commands] section, as the daemon finds it."""
        return cls(socket_path(config.commands.socket), **kwargs)

    def request(self, cmd: str, **fields) -> dict:
        line = json.dumps({"cmd": cmd, "source": self.source, **fields}, allow_nan=False).encode() + b"\n"
        try:
            self._sock.sendall(line)
            while b"\n" not in self._buffer:
                data = self._sock.recv(1 << 16)
                if not data:
                    raise ClientError(f"the daemon at {self.path} closed the connection")
                self._buffer += data
        except (socket.timeout, OSError) as exc:
            raise ClientError(f"no answer from the daemon at {self.path}: {exc}") from None
        reply, self._buffer = self._buffer.split(b"\n", 1)
        answer = json.loads(reply)
        if "error" in answer:
            raise CommandError(answer["error"])
        return answer["ok"]

    # -- the commands -----------------------------------------------------------------------

    def velocity(self, vx: float, vy: float, wz: float, frame: str = "body") -> dict:
        """m/s, m/s, rad/s; held for [commands] timeout_s unless sent again."""
        return self.request("velocity", vx=vx, vy=vy, wz=wz, frame=frame)

    def goal(self, x: float, y: float, phi: float, relative: bool = False) -> dict:
        return self.request("goal", x=x, y=y, phi=phi, relative=relative)

    def path(self, waypoints) -> dict:
        return self.request("path", waypoints=[list(p) for p in waypoints])

    def trajectory(self, name: str) -> dict:
        return self.request("trajectory", name=name)

    def set_pose(self, x: float, y: float, phi: float) -> dict:
        return self.request("set-pose", x=x, y=y, phi=phi)

    def stop(self) -> dict:
        return self.request("stop")

    def hold(self) -> dict:
        return self.request("hold")

    def arm(self) -> dict:
        return self.request("arm")

    def disarm(self) -> dict:
        return self.request("disarm")

    def clear_fault(self) -> dict:
        return self.request("clear-fault")

    def estop(self) -> dict:
        return self.request("estop")

    def status(self) -> dict:
        return self.request("status")

    def set_parameter(self, **controller) -> dict:
        """New [controller] values, e.g. ``set_parameter(kp=[30, 30, 30])`` (``lambda_`` for lambda),
        checked by the daemon as the config file is and against condition (14), applied between ticks."""
        return self.request("set-parameter", controller={k.rstrip("_"): list(v) for k, v in controller.items()})

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
