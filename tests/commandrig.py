"""A daemon holding on localcan, with firmware-sim, that a test commands through the real socket."""

from __future__ import annotations

import time

from omr_rt.client import Client, ClientError

from daemonrig import finish, start_daemon, write_config
from simhost import ProcessSim

HOLDING = """
[daemon]
on_start = "hold"
"""


class CommandedRun:
    """firmware-sim and ``omr-rt run`` (holding once armed); ``client`` once the daemon holds."""

    def __init__(self, tmp_path, channel, extra: str = "", lockstep: bool = False, duration: float = 60):
        self.config = write_config(tmp_path, HOLDING + extra)
        self.socket = tmp_path / f"{self.config.stem}.sock"
        self.log = tmp_path / "commanded.mcap"
        self.sim = ProcessSim(channel, self.config, lockstep=lockstep)
        self.daemon = start_daemon(channel, self.config, *(["--lockstep"] if lockstep else []), "--duration",
                                   duration, log=self.log)
        self.client = self._connect()
        self.wait_for(lambda s: s["state"] == "HOLD", 20.0)

    def _connect(self, timeout_s: float = 20.0) -> Client:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return Client(self.socket, source="test")
            except ClientError:
                if time.monotonic() > deadline or self.daemon.poll() is not None:
                    raise
                time.sleep(0.05)

    def wait_for(self, condition, timeout_s: float) -> dict:
        """Poll status until ``condition(status)``; the last status."""
        deadline = time.monotonic() + timeout_s
        while True:
            status = self.client.status()
            if condition(status):
                return status
            assert time.monotonic() < deadline, status
            time.sleep(0.02)

    def stop(self) -> tuple[int, dict, str, dict]:
        """SIGTERM to the daemon: (exit code, its summary, its stderr, the simulator's summary)."""
        self.client.close()
        self.daemon.terminate()
        code, summary, err = finish(self.daemon)
        return code, summary, err, self.sim.stop()

    def __enter__(self) -> "CommandedRun":
        return self

    def __exit__(self, *exc) -> None:
        """Whatever the test did: nothing is left running."""
        if self.daemon.poll() is None:
            self.daemon.kill()
            self.daemon.communicate()
        if self.sim.proc.poll() is None:
            self.sim.proc.kill()
            self.sim.proc.communicate()
