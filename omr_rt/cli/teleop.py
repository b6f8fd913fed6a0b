"""``omr-rt teleop``: drive the robot from the keyboard (or a joystick), with its state on one screen.

Arrows or WASD move in x/y (body frame), Q/E turn, space stops, +/- change
the speed, X quits. While a key is held, a velocity command goes out at 20 Hz;
the daemon's deadman ([commands] timeout_s) stops the robot when they stop
coming. A terminal reports no key release: a key counts as held while its
auto-repeat goes on (0.6 s after the first press, then 0.15 s after each
repeat), and its release sends a stop. Closing the terminal (SIGHUP) or
quitting sends a stop too. ``--joystick [DEV]`` reads a Linux joystick
(``/dev/input/js0``: axes 0 and 1 move, axis 3 turns) instead of keys.
"""

from __future__ import annotations

import curses
import os
import signal
import struct
import time

from ..commands.protocol import CommandError
from ..errors import OmrError
from .send import add_socket_arguments, connect
from .status import _vec

RATE_HZ = 20.0
FIRST_HOLD_S, REPEAT_HOLD_S = 0.6, 0.15  # a terminal's auto-repeat delay, and its interval with margin
STATUS_EVERY_S = 0.25
KEYS = {  # key -> (vx, vy, wz) direction, body frame
    curses.KEY_UP: (1, 0, 0), ord("w"): (1, 0, 0), curses.KEY_DOWN: (-1, 0, 0), ord("s"): (-1, 0, 0),
    curses.KEY_LEFT: (0, 1, 0), ord("a"): (0, 1, 0), curses.KEY_RIGHT: (0, -1, 0), ord("d"): (0, -1, 0),
    ord("q"): (0, 0, 1), ord("e"): (0, 0, -1),
}
_JS_EVENT = struct.Struct("<IhBB")  # time [ms], value, type, number (linux/joystick.h)
JS_AXIS = 0x02


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("teleop", help="drive the robot from the keyboard or a joystick")
    add_socket_arguments(p)
    p.add_argument("--speed", type=float, default=0.1, metavar="V", help="m/s (turning: 3 V rad/s); default 0.1")
    p.add_argument("--joystick", nargs="?", const="/dev/input/js0", metavar="DEV",
                   help="read a Linux joystick device (default /dev/input/js0)")
    p.set_defaults(func=run)


class HeldKeys:
    """Which keys count as held, from key events alone."""

    def __init__(self):
        self.until: dict[int, float] = {}

    def press(self, key: int, now: float) -> None:
        self.until[key] = now + (REPEAT_HOLD_S if key in self.until else FIRST_HOLD_S)

    def held(self, now: float) -> list[int]:
        for key in [k for k, t in self.until.items() if t < now]:
            del self.until[key]
        return list(self.until)


class Joystick:
    """A Linux joystick device read without blocking: its axes, -1..1."""

    def __init__(self, path: str):
        try:
            self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        except OSError as exc:
            raise OmrError(f"cannot open joystick {path}: {exc.strerror}") from None
        self.axes: dict[int, float] = {}

    def read(self) -> None:
        while True:
            try:
                data = os.read(self.fd, _JS_EVENT.size * 64)
            except BlockingIOError:
                return
            if not data:
                return
            for _, value, kind, number in _JS_EVENT.iter_unpack(data[:len(data) - len(data) % _JS_EVENT.size]):
                if kind & JS_AXIS:
                    self.axes[number] = value / 32767.0

    def velocity(self, speed: float) -> tuple[float, float, float]:
        dead = lambda v: 0.0 if abs(v) < 0.1 else v  # noqa: E731
        a = self.axes
        return (-dead(a.get(1, 0.0)) * speed, -dead(a.get(0, 0.0)) * speed, -dead(a.get(3, 0.0)) * 3 * speed)


def velocity_of(keys, speed: float) -> tuple[float, float, float]:
    vx = vy = wz = 0.0
    for key in keys:
        dx, dy, dw = KEYS[key]
        vx, vy, wz = vx + dx * speed, vy + dy * speed, wz + dw * 3 * speed
    return vx, vy, wz


def run(args) -> int:
    client = connect(args, "omr-rt teleop")
    joystick = Joystick(args.joystick) if args.joystick else None
    hung_up = []
    signal.signal(signal.SIGHUP, lambda *_: hung_up.append(True))
    try:
        return curses.wrapper(lambda screen: _drive(screen, client, joystick, args.speed, hung_up))
    finally:
        try:
            client.stop()  # whatever way it ends: no velocity is left to the deadman alone
        except OmrError:
            pass
        client.close()


def _drive(screen, client, joystick, speed: float, hung_up) -> int:
    curses.curs_set(0)
    screen.nodelay(True)
    held, moving, status, answer = HeldKeys(), False, {}, "-"
    next_status = 0.0
    while not hung_up:
        now = time.monotonic()
        key = screen.getch()
        while key != -1:
            if key in (ord("x"), ord("X")):
                return 0
            if key == ord(" "):
                held.until.clear()
                answer = _send(client.stop)
                moving = False
            elif key in (ord("+"), ord("=")):
                speed = min(speed * 1.25, 5.0)
            elif key == ord("-"):
                speed = max(speed / 1.25, 0.01)
            elif key in KEYS:
                held.press(key, now)
            key = screen.getch()
        if joystick is not None:
            joystick.read()
            velocity = joystick.velocity(speed)
        else:
            velocity = velocity_of(held.held(now), speed)
        if any(velocity):
            answer = _send(lambda: client.velocity(*velocity, frame="body"))
            moving = True
        elif moving:
            answer = _send(client.stop)  # released: stop now rather than at the deadman
            moving = False
        if now >= next_status:
            try:
                status = client.status()
            except (CommandError, OmrError) as exc:
                answer = f"error: {exc}"
            next_status = now + STATUS_EVERY_S
        _draw(screen, speed, velocity, status, answer)
        time.sleep(max(0.0, now + 1.0 / RATE_HZ - time.monotonic()))
    return 0


def _send(call) -> str:
    try:
        return f"ok {call()}"
    except CommandError as exc:
        return f"refused: {exc}"


def _draw(screen, speed, velocity, status, answer) -> None:
    lines = [
        "omr-rt teleop: arrows/WASD move, Q/E turn, space stops, +/- speed, X quits",
        f"speed {speed:.2f} m/s, {3 * speed:.2f} rad/s",
        f"command vx {velocity[0]:+.3f} vy {velocity[1]:+.3f} wz {velocity[2]:+.3f} (body frame)",
        f"state {status.get('state', '?')}  source {status.get('source', '?')}"
        + (f"  fault: {status['fault']}" if status.get("fault") else ""),
        f"pose {_vec(status.get('pose'))}  velocity {_vec(status.get('velocity'))}",
        f"last answer: {answer}",
    ]
    screen.erase()
    height, width = screen.getmaxyx()
    for row, line in enumerate(lines[:height]):
        screen.addnstr(row, 0, line, max(1, width - 1))
    screen.refresh()
