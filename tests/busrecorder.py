"""A member of the bus that keeps every frame it sees: what the boards really received."""

from __future__ import annotations

import struct
import threading
import time

import can

from omr_rt.canbus import cansimple as cs

TORQUE, STATE, ESTOP = cs.SetInputTorque.CMD, cs.SetAxisState.CMD, cs.Estop.CMD


class BusRecorder:
    """Joins localcan bus ``channel`` and records (timestamp, id, data) in a thread until ``stop()``."""

    def __init__(self, channel: str):
        self.bus = can.Bus(interface="localcan", channel=channel)
        self.frames: list[tuple[float, int, bytes]] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._record, daemon=True)
        self._thread.start()

    def _record(self) -> None:
        while not self._done.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None and not msg.is_remote_frame:
                self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def wait_until_controlling(self, timeout_s: float = 30.0, nodes=(0, 1, 2)) -> float:
        """Until every node has been put in closed loop and then sent a non-zero torque (the daemon
        controls: past its start-up and arming); the bus time of that. AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            frames = list(self.frames)
            started = [_controlled_from(frames, node) for node in nodes]
            if all(s is not None for s in started):
                return max(started)
            time.sleep(0.02)
        raise AssertionError(f"the daemon did not control the robot within {timeout_s} s")

    def stop(self) -> list[tuple[float, int, bytes]]:
        self._done.set()
        self._thread.join(5)
        self.bus.shutdown()
        return self.frames


def _controlled_from(frames, node: int) -> float | None:
    closed = False
    for stamp, cmd, value in commands(frames, node):
        if cmd == STATE:
            closed = value == cs.AxisState.CLOSED_LOOP_CONTROL
        elif closed and value != 0.0:
            return stamp
    return None


def commands(frames, node: int):
    """(timestamp, cmd, value) of the torque and axis-state commands to ``node``, in bus order."""
    out = []
    for stamp, ident, data in frames:
        n, cmd = cs.split_id(ident)
        if n == node and cmd == TORQUE:
            out.append((stamp, cmd, struct.unpack_from("<f", data)[0]))
        elif n == node and cmd == STATE:
            out.append((stamp, cmd, struct.unpack_from("<I", data)[0]))
    return out


def stopped_safely(frames, nodes=(0, 1, 2)) -> bool:
    """Per node: its last torque command is zero, and Set_Axis_State(IDLE) follows it, after which
    no torque is commanded."""
    for node in nodes:
        seen = commands(frames, node)
        torques = [k for k, (_, cmd, _) in enumerate(seen) if cmd == TORQUE]
        idles = [k for k, (_, cmd, v) in enumerate(seen) if cmd == STATE and v == cs.AxisState.IDLE]
        if not torques or not idles or seen[torques[-1]][2] != 0.0 or idles[-1] < torques[-1]:
            return False
    return True
