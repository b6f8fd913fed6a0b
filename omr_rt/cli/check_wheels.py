"""``omr-rt check-wheels``: turn each wheel by hand, see which node moved which way, get the [can] lines."""

from __future__ import annotations

import sys

from ..boards.wheels import BusWatch, mapping_lines, spin, watch_turn
from ..canbus import cansimple as cs
from ..canbus.bus import open_bus
from ..errors import ConfigError, OmrError
from .common import add_config_argument, load_config, positive_float


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("check-wheels", help="find which node drives which wheel, and which way round")
    add_config_argument(p)
    p.add_argument("--interface", help="python-can interface (default: [can] interface)")
    p.add_argument("--channel", help="python-can channel (default: [can] channel)")
    p.add_argument("--timeout", default="120", metavar="S", help="wait this long for each wheel (default 120 s)")
    p.add_argument("--spin", action="store_true", help="then spin each wheel in the air at a small torque, "
                                                       "after a confirmation")
    p.add_argument("--spin-torque", default="0.05", metavar="NM", help="at the wheel (default 0.05 N m)")
    p.add_argument("--spin-time", default="1.0", metavar="S", help="per wheel (default 1 s)")
    p.set_defaults(func=run)


def say(text: str = "") -> None:
    print(text, flush=True)


def run(args) -> int:
    config = load_config(args)
    timeout, torque, spin_s = (positive_float(v) for v in (args.timeout, args.spin_torque, args.spin_time))
    if torque > config.daemon.torque_limit_nm:
        raise ConfigError(f"--spin-torque {torque:g} N m is above [daemon] torque_limit_nm")
    can_cfg, angles = config.can, config.robot.wheel_angles_deg
    bus = open_bus(args.interface or can_cfg.interface, args.channel or can_cfg.channel, can_cfg.bitrate)
    try:
        watch = BusWatch(bus)
        for node in can_cfg.node_ids:  # heartbeats and estimates of everyone on the bus, configured or not
            bus.send(_rtr(node, cs.Heartbeat.CMD))
        watch.wait(0.5)
        armed = [n for n, s in watch.states.items() if s == cs.AxisState.CLOSED_LOOP_CONTROL]
        if armed:
            raise ConfigError(f"node(s) {armed} are armed (closed loop): stop the daemon first; the boards must be "
                              "IDLE to turn the wheels by hand")
        if not watch.positions:
            raise OmrError("no encoder estimates on the bus: are the boards on and sending them "
                           "(<axis>.config.can.encoder_msg_rate_ms)?")
        say(f"boards sending estimates: nodes {sorted(watch.positions)}; [can] node_ids = {list(can_cfg.node_ids)}")
        say("Lift the robot so that its wheels turn freely. The boards stay IDLE.")
        found_nodes, found_dirs = [], []
        for wheel in range(3):
            prompt = (f"Wheel {wheel + 1} (it pushes towards {angles[wheel]:g} deg, 0 deg the robot's front, 90 deg "
                      f"its left): turn it by hand about a quarter turn the way it pushes, then let go.")
            turn = watch_turn(watch, can_cfg.gear_ratio, timeout, asked=lambda: say(prompt))
            if turn is None or turn.mover() is None:
                raise OmrError(f"no wheel turned within {timeout:g} s (wheel {wheel + 1})")
            node, rev = turn.mover()
            if turn.ambiguous():
                raise OmrError(f"wheel {wheel + 1}: nodes {[node] + turn.ambiguous()} all moved: turn one wheel "
                               "at a time, with the robot lifted")
            direction = 1 if rev > 0 else -1
            say(f"  wheel {wheel + 1}: node {node} moved {rev:+.3f} rev at the motor "
                f"({'forward' if direction > 0 else 'backward: its motor is mounted the other way round'})")
            if node in found_nodes:
                raise OmrError(f"wheel {wheel + 1} moved node {node}, as wheel {found_nodes.index(node) + 1} did: "
                               "turn each wheel once, in order")
            found_nodes.append(node)
            found_dirs.append(direction)
        say()
        right = tuple(found_nodes) == tuple(can_cfg.node_ids) and tuple(found_dirs) == tuple(can_cfg.wheel_directions)
        if right:
            say(f"The mapping in {config.source} is right: node_ids = {list(can_cfg.node_ids)}, "
                f"wheel_directions = {list(can_cfg.wheel_directions)}.")
        else:
            say(f"{config.source} says node_ids = {list(can_cfg.node_ids)}, wheel_directions = "
                f"{list(can_cfg.wheel_directions)}; the wheels say otherwise. Put these lines in its [can] section:")
            for line in mapping_lines(found_nodes, found_dirs):
                say(f"    {line}")
        if args.spin:
            _spin(watch, found_nodes, found_dirs, torque / can_cfg.gear_ratio, spin_s)
        return 0
    finally:
        bus.shutdown()


def _spin(watch, nodes, directions, motor_torque_nm: float, seconds: float) -> None:
    say()
    say(f"Spin each wheel in its push direction at {motor_torque_nm:g} N m (motor) for {seconds:g} s, one after the "
        "other, through the mapping found? The robot must be lifted. [y/N] ")
    if sys.stdin.readline().strip().lower() not in ("y", "yes"):
        say("not spun")
        return
    for wheel, (node, direction) in enumerate(zip(nodes, directions)):
        say(f"  wheel {wheel + 1} (node {node}): spinning; it should turn the way it pushes")
        rev = spin(watch, node, direction * motor_torque_nm, seconds)
        ok = rev * direction > 0
        say(f"  wheel {wheel + 1} (node {node}): its motor turned {rev:+.3f} rev: "
            + ("as commanded" if ok else "NOT as commanded: check the wiring of this board's encoder"))
    say("spun each wheel; every board IDLE again")


def _rtr(node: int, cmd: int):
    import can

    return can.Message(arbitration_id=cs.arbitration_id(node, cmd), is_remote_frame=True, is_extended_id=False, dlc=8)
