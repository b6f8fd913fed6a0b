"""``omr-rt check-wheels``: which node drives which wheel, and which way round its motor is mounted.

A person turns each wheel by hand (the boards IDLE, the robot lifted) in its
push direction, the direction ``[robot] wheel_angles_deg`` gives it; the
encoder of the node that moved most, and the sign of its motor's turn, say
``[can] node_ids`` and ``wheel_directions``. With ``--spin``, each wheel is
then driven at a small torque through the mapping found, one at a time, for
the person to see it turn its push direction (a second check).

:class:`BusWatch` reads every frame of every node (a wrong node id is a node
the config does not name); the rest is pure arithmetic on its positions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from ..canbus import cansimple as cs
from ..canbus.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_RTR, from_message

MOVED_WHEEL_TURNS = 0.05  # a hand turn counts once a wheel has turned this far
STILL_S = 0.4  # and is over once no encoder has moved for this long
STILL_WHEEL_TURNS = 0.003


class BusWatch:
    """Every node's newest encoder position [rev at the motor] and axis state, from all frames on the bus."""

    def __init__(self, bus):
        self.bus = bus
        self.positions: dict[int, float] = {}
        self.states: dict[int, int] = {}
        self._recv_records = getattr(bus, "recv_records", None)

    def poll(self) -> None:
        if self._recv_records is not None:
            records = self._recv_records()
        else:
            records = []
            while (msg := self.bus.recv(0.0)) is not None:
                records.append(from_message(msg))
        for _, ident, flags, _, data in records:
            if flags & (FLAG_RTR | FLAG_ERROR | FLAG_EXTENDED):
                continue
            node, cmd = cs.split_id(ident)
            if cmd == cs.EncoderEstimates.CMD and len(data) >= 8:
                pos, _ = cs.ENCODER_LAYOUT.unpack_from(data)
                if math.isfinite(pos):
                    self.positions[node] = pos
            elif cmd == cs.Heartbeat.CMD and len(data) >= 5:
                self.states[node] = data[4]

    def send(self, node: int, message) -> None:
        import can

        frame_id, data = cs.encode(node, message)
        self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))

    def wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.poll()
            time.sleep(0.005)


@dataclass(frozen=True)
class Turn:
    """What one wheel's turn moved: per node, its motor's turn [rev]."""

    moves: dict

    def mover(self) -> tuple[int, float] | None:
        """(node, rev) of the node that turned most, if any did."""
        if not self.moves:
            return None
        node = max(self.moves, key=lambda n: abs(self.moves[n]))
        return node, self.moves[node]

    def ambiguous(self) -> list[int]:
        """Other nodes that turned at least half as much: two motors on one wheel, or a wheel pushed."""
        found = self.mover()
        if found is None:
            return []
        return sorted(n for n, d in self.moves.items() if n != found[0] and abs(d) >= abs(found[1]) / 2)


def watch_turn(watch: BusWatch, gear_ratio: float, timeout_s: float, asked=lambda: None,
               clock=time.monotonic) -> Turn | None:
    """Where every wheel is, then ``asked()`` (the prompt: the person may turn from then on), then wait for a
    hand to turn some wheel and let go; what moved, or None after ``timeout_s`` of nothing."""
    watch.wait(0.1)
    start = dict(watch.positions)
    asked()
    moved, deadline = False, clock() + timeout_s
    last, still_since = dict(start), clock()
    while True:
        watch.wait(0.02)
        now = clock()
        pos = watch.positions
        if not moved:
            moved = any(abs(pos[n] - start.get(n, pos[n])) > MOVED_WHEEL_TURNS * gear_ratio for n in pos)
            if not moved and now > deadline:
                return None
        if any(abs(pos[n] - last.get(n, pos[n])) > STILL_WHEEL_TURNS * gear_ratio for n in pos):
            still_since = now
        last = dict(pos)
        if moved and now - still_since >= STILL_S:
            return Turn({n: pos[n] - start[n] for n in pos if n in start})


def mapping_lines(node_ids, directions) -> list[str]:
    return ["[can]", f"node_ids = {list(node_ids)}", f"wheel_directions = {list(directions)}"]


def spin(watch: BusWatch, node: int, motor_torque_nm: float, seconds: float, arm_timeout_s: float = 1.0) -> float:
    """Arm ``node`` in torque mode, drive it at ``motor_torque_nm`` for ``seconds`` (fed every 10 ms, as its
    watchdog needs), then zero torque and IDLE whatever happens; its motor's turn [rev]."""
    watch.poll()
    start = watch.positions.get(node, 0.0)
    try:
        watch.send(node, cs.ClearErrors(0))
        watch.send(node, cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH))
        watch.send(node, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL))
        deadline = time.monotonic() + arm_timeout_s
        while watch.states.get(node) != cs.AxisState.CLOSED_LOOP_CONTROL:
            watch.send(node, cs.SetInputTorque(0.0))
            watch.wait(0.01)
            if time.monotonic() > deadline:
                raise TimeoutError(f"node {node} did not arm within {arm_timeout_s:g} s")
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            watch.send(node, cs.SetInputTorque(motor_torque_nm))
            watch.wait(0.01)
    finally:
        watch.send(node, cs.SetInputTorque(0.0))
        watch.send(node, cs.SetAxisState(cs.AxisState.IDLE))
    watch.wait(0.3)
    return watch.positions.get(node, start) - start
