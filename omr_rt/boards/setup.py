"""``omr-rt setup-boards``: the settings the config needs, written to the boards over CAN.

:func:`plan` compares what the boards hold (read by RxSdo) with
:func:`~omr_rt.boards.board_settings.wanted_settings`; :func:`apply` writes the
changes (RxSdo writes), reads them back, then saves and reboots each board
(Reboot with save_configuration: ODrive keeps the settings over power
cycles). Not for a running daemon: the boards must be IDLE. The waits here
block; this is a tool, not the loop.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from ..canbus import cansimple as cs
from ..errors import BusError, ConfigError
from .board_settings import wanted_settings


@dataclass(frozen=True)
class Change:
    node: int
    path: str
    now: object  # None: not read
    new: object


def _same(endpoint, a, b) -> bool:
    if a is None:
        return False
    if endpoint.type == "float":  # as the board holds it: float32
        fa, fb = (struct.unpack("<f", struct.pack("<f", float(v)))[0] for v in (a, b))
        return fa == fb or (math.isnan(fa) and math.isnan(fb))
    return (bool(a) == bool(b)) if endpoint.type == "bool" else int(a) == int(b)


def read_values(hw, endpoints, paths, timeout_s: float = 1.0) -> dict[int, dict]:
    """node -> {path: value} of what the boards answer to RxSdo reads (asked again every 0.2 s)."""
    ids = {endpoints[p].id: p for p in paths if p in endpoints}  # plan() names the ones the file lacks
    for board in hw.reports:
        board.sdo.clear()
    deadline, next_ask = time.monotonic() + timeout_s, 0.0
    while True:
        pending = {b.node_id: [i for i in ids if i not in b.sdo] for b in hw.reports}
        if not any(pending.values()) or time.monotonic() > deadline:
            break
        if time.monotonic() >= next_ask:
            for node, missing in pending.items():
                for endpoint_id in missing:
                    hw.send_message(node, cs.RxSdo(cs.SdoOpcode.READ, endpoint_id))
            next_ask = time.monotonic() + 0.2
        time.sleep(0.005)
        hw.read()
    return {b.node_id: {ids[i]: endpoints[ids[i]].unpack(v.ljust(4, b"\0")) for i, (v, _) in b.sdo.items() if i in ids}
            for b in hw.reports}


def plan(values: dict[int, dict], endpoints, config) -> tuple[list[Change], list[str]]:
    """The changes the config needs, and the settings the endpoints file does not have."""
    wanted = wanted_settings(config)
    changes, absent = [], [p for p in wanted if p not in endpoints]
    for node, held in values.items():
        for path, new in wanted.items():
            if path in endpoints and not _same(endpoints[path], held.get(path), new):
                changes.append(Change(node, path, held.get(path), new))
    return changes, absent


def apply(hw, endpoints, changes: list[Change], reboot_timeout_s: float = 5.0) -> list[int]:
    """Write ``changes``, read them back, save and reboot the boards written to; the nodes rebooted.
    BusError when a board does not take a value or does not come back."""
    for change in changes:
        endpoint = endpoints[change.path]
        hw.send_message(change.node, cs.RxSdo(cs.SdoOpcode.WRITE, endpoint.id, endpoint.pack(change.new)))
        time.sleep(0.002)  # a board answers (0.6.11) or takes it within its 1 ms tick
    nodes = sorted({c.node for c in changes})
    back = read_values(hw, endpoints, sorted({c.path for c in changes}))
    wrong = [c for c in changes if not _same(endpoints[c.path], back.get(c.node, {}).get(c.path), c.new)]
    if wrong:
        c = wrong[0]
        raise BusError(f"node {c.node} did not take {c.path} = {c.new} (reads {back.get(c.node, {}).get(c.path)}); "
                       "nothing was saved")
    counts = {n: hw.axes[n].heartbeat_count for n in nodes}
    for node in nodes:
        hw.send_message(node, cs.Reboot(cs.RebootAction.SAVE_CONFIGURATION))
    deadline = time.monotonic() + reboot_timeout_s
    while any(hw.axes[n].heartbeat_count == counts[n] for n in nodes):
        if time.monotonic() > deadline:
            silent = [n for n in nodes if hw.axes[n].heartbeat_count == counts[n]]
            raise BusError(f"node(s) {silent} did not come back within {reboot_timeout_s:g} s of the reboot")
        time.sleep(0.01)
        hw.read()
    return nodes


def check_idle(hw) -> None:
    armed = [a.node_id for a in hw.feedback if a.axis_state == cs.AxisState.CLOSED_LOOP_CONTROL]
    if armed:
        raise ConfigError(f"node(s) {armed} are armed (closed loop): stop the daemon before setting the boards up")
