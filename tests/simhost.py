"""A test acting as the host: starts the simulator, talks CANSimple to it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can

from omr_rt.canbus import cansimple as cs
from omr_rt import config as config_mod
from firmware_sim.process import Simulator

ROOT = Path(__file__).resolve().parent.parent


class ProcessSim:
    """firmware-sim as a real process on localcan."""

    def __init__(self, channel, config_path=None, lockstep=False, extra=(), hand=False):
        args = [sys.executable, "-m", "firmware_sim", "--interface", "localcan", "--channel", channel, "--json"]
        if config_path:
            args += ["--config", str(config_path)]
        if lockstep:
            args.append("--lockstep")
        if hand:
            args.append("--hand")
        self.proc = subprocess.Popen(args + list(extra), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     stdin=subprocess.PIPE if hand else None, text=True)

    def turn(self, wheel: int, turns: float) -> None:
        """A hand turns ``wheel`` (1-3) by ``turns`` wheel turns (with ``hand``)."""
        self.proc.stdin.write(f"turn {wheel} {turns}\n")
        self.proc.stdin.flush()

    def stop(self, sig=signal.SIGTERM) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        if self.proc.stdin is not None:
            self.proc.stdin.close()
            self.proc.stdin = None
        out, err = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])


class ThreadSim:
    """The same simulator in a thread on python-can's virtual bus."""

    def __init__(self, channel, config_path=None, lockstep=False):
        config = config_mod.load(config_path)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.sim = Simulator(config, self.bus)
        self.thread = threading.Thread(target=self.sim.run, kwargs={"lockstep": lockstep}, daemon=True)
        self.thread.start()

    def stop(self, sig=None) -> dict:
        self.sim.stopping = True
        self.thread.join(10)
        self.bus.shutdown()
        return self.sim.summary()


def open_host(kind, channel):
    return can.Bus(interface="localcan" if kind == "localcan" else "virtual", channel=channel)


def start_sim(kind, channel, **kw):
    return ProcessSim(channel, **kw) if kind == "localcan" else ThreadSim(channel, **kw)


def send(bus, node, message):
    frame_id, data = cs.encode(node, message)
    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))


def request(bus, node, cmd):
    bus.send(can.Message(arbitration_id=cs.arbitration_id(node, cmd), is_remote_frame=True,
                         is_extended_id=False, dlc=8))


def wait_for(bus, predicate, timeout=5.0):
    """Receive until predicate(node, message, can_msg) is true; returns that message or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = bus.recv(0.05)
        if msg is None or msg.is_remote_frame or msg.is_error_frame:
            continue
        try:
            node, message = cs.decode(msg.arbitration_id, bytes(msg.data))
        except Exception:
            continue
        if predicate(node, message, msg):
            return message
    return None


def heartbeat_of(bus, node, state=None, timeout=5.0, error_mask=None):
    def match(n, m, _):
        return (n == node and isinstance(m, cs.Heartbeat) and (state is None or m.axis_state == state)
                and (error_mask is None or m.axis_error & error_mask))
    return wait_for(bus, match, timeout)


def arm(bus, nodes=(0, 1, 2), timeout=5.0, feed=True):
    """Arm ``nodes`` as the daemon does, feeding zero torque every 10 ms until each
    heartbeat says CLOSED_LOOP_CONTROL (the watchdog would disarm an unfed axis).
    Returns True when all are armed."""
    assert heartbeat_of(bus, nodes[0], timeout=timeout) is not None, "simulator not on the bus"
    for n in nodes:
        send(bus, n, cs.ClearErrors(0))
        send(bus, n, cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH))
        send(bus, n, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL))
    armed = set()
    deadline = time.monotonic() + timeout
    next_feed = 0.0
    while armed != set(nodes) and time.monotonic() < deadline:
        if feed and time.monotonic() >= next_feed:
            for n in nodes:
                send(bus, n, cs.SetInputTorque(0.0))
            next_feed = time.monotonic() + 0.01
        msg = bus.recv(0.005)
        if msg is None or msg.is_remote_frame:
            continue
        node, cmd = cs.split_id(msg.arbitration_id)
        if cmd == cs.Heartbeat.CMD and node in nodes:
            if cs.Heartbeat.decode(bytes(msg.data)).axis_state == cs.AxisState.CLOSED_LOOP_CONTROL:
                armed.add(node)
    return armed == set(nodes)
