"""Fault injection for the simulated boards: ``--fault KIND:key=value,...``.

Common keys: ``at`` (start, s of simulator time; default 0), ``for`` (duration,
s; default: to the end), ``node`` (a node id; default: every node). Kinds:

  drop        lose encoder frames: ``rate`` (fraction, default 1), ``seed``
  delay       hold encoder frames back: ``ms`` (fixed), ``jitter`` (ms, uniform 0..jitter), ``seed``
  corrupt     damage encoder frames: ``mode`` = nan | inf | length | flip, ``rate`` (default 1), ``seed``
  stall       the node stops sending (heartbeat and encoder) but stays on the bus
  reboot      the node goes silent for ``for`` s (default 0.5), then boots: IDLE heartbeats
  axis-error  the node reports ``code`` (default 0x200, DC_BUS_UNDER_VOLTAGE) and disarms
  babble      a flood of random ids and payloads: ``rate`` (frames/s, default 1000), ``seed``
  spoof       a second source of the node's encoder frames (``node`` required), reporting
              a position ``offset`` rev away (default 0.3) at the same rate; it answers requests too
  send-error  the other bus members' sends fail (localcan, real time), with probability ``rate``
              (default 1), as a full TX queue ("No buffer space available") or a bus nobody acks
  undervoltage  the supply sags at ``rate`` V/s (default 1) down to ``to`` V (default 0)
  overtemp    the motor heats ``rate`` deg C/s faster (default 5)
  torque-limit  a weak motor: it delivers at most ``limit`` N m (default 0.1) whatever it is asked

Misconfigurations, a board's saved settings at boot (``at`` and ``for`` do not apply;
a setup that writes and saves the settings cures them):

  encoder-off   encoder_msg_rate_ms = 0 (no cyclic estimates)
  encoder-slow  encoder_msg_rate_ms = ``ms`` (default 10, ODrive's default)
  watchdog-off  enable_watchdog = false
  vel-limiter   enable_torque_mode_vel_limit = true (ODrive's default)
  old-firmware  Get_Version reports ``version`` (default 0.5.6)

Pure: the injector decides, :mod:`firmware_sim.process` sends.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass, field

from omr_rt.errors import ConfigError

MISCONFIGURATIONS = ("encoder-off", "encoder-slow", "watchdog-off", "vel-limiter", "old-firmware")
KINDS = ("drop", "delay", "corrupt", "stall", "reboot", "axis-error", "babble", "spoof", "send-error", "undervoltage",
         "overtemp", "torque-limit") + MISCONFIGURATIONS
_KEYS = {
    "drop": {"rate", "seed"},
    "delay": {"ms", "jitter", "seed"},
    "corrupt": {"mode", "rate", "seed"},
    "stall": set(),
    "reboot": set(),
    "axis-error": {"code"},
    "babble": {"rate", "seed"},
    "spoof": {"offset"},
    "send-error": {"rate", "seed"},
    "undervoltage": {"rate", "to"},
    "overtemp": {"rate"},
    "torque-limit": {"limit"},
    "encoder-off": set(),
    "encoder-slow": {"ms"},
    "watchdog-off": set(),
    "vel-limiter": set(),
    "old-firmware": {"version"},
}
COMMON = {"at", "for", "node"}
CORRUPT_MODES = ("nan", "inf", "length", "flip")


@dataclass
class Fault:
    kind: str
    at: float = 0.0
    duration: float | None = None
    node: int | None = None
    params: dict = field(default_factory=dict)
    rng: random.Random = field(default_factory=random.Random)
    fired: bool = False  # one-shot kinds (axis-error, reboot) have acted
    booted: bool = False  # reboot: the silence is over

    def active(self, now: float) -> bool:
        return now >= self.at and (self.duration is None or now < self.at + self.duration)

    def applies(self, node: int) -> bool:
        return self.node is None or self.node == node

    def describe(self) -> str:
        where = "all nodes" if self.node is None else f"node {self.node}"
        span = f"from {self.at:g} s" + ("" if self.duration is None else f" for {self.duration:g} s")
        extra = "".join(f", {k}={v}" for k, v in self.params.items())
        return f"{self.kind} on {where} {span}{extra}"


def _number(spec: str, key: str, text: str) -> float:
    try:
        value = float(int(text, 0)) if key in ("node", "code", "seed") else float(text)
    except ValueError:
        raise ConfigError(f"fault {spec!r}: {key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"fault {spec!r}: {key} must be finite")
    return value


def parse_fault(spec: str) -> Fault:
    """``stall:node=1,at=2.0`` -> Fault; ConfigError with one line on anything else."""
    kind, _, rest = spec.partition(":")
    if kind not in KINDS:
        raise ConfigError(f"fault {spec!r}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    fault = Fault(kind)
    seed = 1
    for item in filter(None, rest.split(",")):
        key, eq, text = item.partition("=")
        if not eq:
            raise ConfigError(f"fault {spec!r}: expected key=value, got {item!r}")
        if key not in COMMON | _KEYS[kind]:
            known = ", ".join(sorted(COMMON | _KEYS[kind]))
            raise ConfigError(f"fault {spec!r}: unknown key {key!r} for {kind} (known: {known})")
        if key == "version":
            parts = text.split(".")
            if len(parts) != 3 or not all(p.isdigit() and int(p) < 256 for p in parts):
                raise ConfigError(f"fault {spec!r}: version must be a.b.c, got {text!r}")
            fault.params["version"] = tuple(int(p) for p in parts)
            continue
        if key == "mode":
            if text not in CORRUPT_MODES:
                raise ConfigError(f"fault {spec!r}: mode must be one of {', '.join(CORRUPT_MODES)}")
            fault.params["mode"] = text
            continue
        value = _number(spec, key, text)
        if key == "at":
            fault.at = value
        elif key == "for":
            fault.duration = value
        elif key == "node":
            fault.node = int(value)
        elif key == "seed":
            seed = int(value)
        else:
            fault.params[key] = value
    for key in ("rate", "ms", "jitter", "for", "at", "to", "limit"):
        value = fault.duration if key == "for" else fault.at if key == "at" else fault.params.get(key)
        if value is not None and value < 0:
            raise ConfigError(f"fault {spec!r}: {key} must be >= 0")
    if kind in ("drop", "corrupt", "send-error") and fault.params.get("rate", 1.0) > 1.0:
        raise ConfigError(f"fault {spec!r}: rate is a fraction in [0, 1]")
    if kind == "corrupt":
        fault.params.setdefault("mode", "nan")
    if kind == "reboot" and fault.duration is None:
        fault.duration = 0.5
    if kind == "spoof" and fault.node is None:
        raise ConfigError(f"fault {spec!r}: spoof needs node=")
    fault.rng = random.Random(seed)
    return fault


class FaultInjector:
    """What the faults do to the boards' traffic at simulator time ``now``."""

    def __init__(self, faults):
        self.faults = list(faults)
        self.counts = {kind: 0 for kind in KINDS}

    def silent(self, node: int, now: float) -> bool:
        """stall and the silent part of reboot: the node sends nothing."""
        return any(f.kind in ("stall", "reboot") and f.applies(node) and f.active(now) for f in self.faults)

    def encoder_frame(self, node: int, data: bytes, now: float):
        """The encoder payload as sent: None (dropped), or (delay_s, payload)."""
        delay = 0.0
        for f in self.faults:
            if not (f.active(now) and f.applies(node)):
                continue
            if f.kind == "drop" and f.rng.random() < f.params.get("rate", 1.0):
                self.counts["drop"] += 1
                return None
            if f.kind == "delay":
                delay += f.params.get("ms", 0.0) / 1e3 + f.rng.uniform(0.0, f.params.get("jitter", 0.0) / 1e3)
                self.counts["delay"] += 1
            if f.kind == "corrupt" and f.rng.random() < f.params.get("rate", 1.0):
                data = self._corrupt(f, data)
                self.counts["corrupt"] += 1
        return delay, data

    @staticmethod
    def _corrupt(f: Fault, data: bytes) -> bytes:
        mode = f.params["mode"]
        if mode == "nan":
            return struct.pack("<ff", math.nan, struct.unpack_from("<f", data, 4)[0])
        if mode == "inf":
            return struct.pack("<ff", struct.unpack_from("<f", data)[0], math.inf)
        if mode == "length":
            return data[:5]
        flipped = bytearray(data)
        flipped[f.rng.randrange(len(flipped))] ^= 0xFF
        return bytes(flipped)

    def send_errors(self, now: float, lease_s: float) -> tuple[float, float]:
        """(rate, for how long [s]) of the send errors to inject at ``now``: the active send-error
        fault's rate, for at most ``lease_s`` (renewed every tick, so that they end with the fault
        or with the simulator); (0, 0) when none is active."""
        for f in self.faults:
            if f.kind == "send-error" and f.active(now):
                self.counts["send-error"] += 1
                remaining = lease_s if f.duration is None else min(lease_s, f.at + f.duration - now)
                return f.params.get("rate", 1.0), max(0.0, remaining)
        return 0.0, 0.0

    def due_events(self, now: float):
        """One-shot actions that start now: [('axis-error', node, code) | ('reboot', node)]."""
        out = []
        for f in self.faults:
            if f.kind in ("axis-error", "reboot") and not f.fired and now >= f.at:
                f.fired = True
                out.append((f.kind, f.node, int(f.params.get("code", 0x200))))
        return out

    def reboot_ends(self, now: float):
        """Nodes whose reboot silence ended since the last call (they boot: IDLE)."""
        ended = []
        for f in self.faults:
            if f.kind == "reboot" and f.fired and not f.booted and now >= f.at + f.duration:
                f.booted = True
                ended.append(f.node)
        return ended

    def babble(self, now: float, dt: float):
        """Random frames to send during this tick of length dt: [(id, data)]."""
        out = []
        for f in self.faults:
            if f.kind == "babble" and f.active(now):
                rate = f.params.get("rate", 1000.0)
                n = int(rate * dt) + (1 if f.rng.random() < (rate * dt) % 1 else 0)
                for _ in range(n):
                    out.append((f.rng.randrange(0x800), bytes(f.rng.randrange(256) for _ in range(f.rng.randrange(9)))))
                self.counts["babble"] += n
        return out

    def spoofs(self, node: int, now: float):
        """Offsets [rev] of the spoofing sources of ``node`` active now."""
        out = [f.params.get("offset", 0.3) for f in self.faults
               if f.kind == "spoof" and f.node == node and f.active(now)]
        self.counts["spoof"] += len(out)
        return out

    # -- the physics' faults (firmware_sim.electrics) -----------------------------------------------

    def _active(self, kind: str, node, now: float):
        return [f for f in self.faults if f.kind == kind and f.active(now) and (node is None or f.applies(node))]

    def supply_voltage(self, nominal_v: float, now: float) -> float:
        """The supply after undervoltage faults: falling at their rate from their start [V]."""
        volts = nominal_v
        for f in self._active("undervoltage", None, now):
            volts = max(f.params.get("to", 0.0), volts - f.params.get("rate", 1.0) * (now - f.at))
        return volts

    def extra_heating(self, node: int, now: float) -> float:
        """deg C/s an overtemp fault adds to the node's motor."""
        return sum(f.params.get("rate", 5.0) for f in self._active("overtemp", node, now))

    def torque_limit(self, node: int, now: float) -> float | None:
        """What a weak motor (torque-limit) delivers at most [N m], or None."""
        limits = [f.params.get("limit", 0.1) for f in self._active("torque-limit", node, now)]
        return min(limits) if limits else None

    def duplicated(self, node: int, now: float) -> bool:
        """A second board answers with this node's id (spoof)."""
        return any(f.kind == "spoof" and f.node == node and f.active(now) for f in self.faults)

    def misconfigure(self, boards) -> None:
        """The misconfigurations: the boards' saved settings (and versions) at boot."""
        changes = {"encoder-off": ("axis0.config.can.encoder_msg_rate_ms", lambda f: 0),
                   "encoder-slow": ("axis0.config.can.encoder_msg_rate_ms", lambda f: int(f.params.get("ms", 10))),
                   "watchdog-off": ("axis0.config.enable_watchdog", lambda f: False),
                   "vel-limiter": ("axis0.controller.config.enable_torque_mode_vel_limit", lambda f: True)}
        for f in self.faults:
            if f.kind not in MISCONFIGURATIONS:
                continue
            for node, axis in boards.axes.items():
                if not f.applies(node):
                    continue
                if f.kind == "old-firmware":
                    major, minor, revision = f.params.get("version", (0, 5, 6))
                    v = axis.version
                    axis.version = type(v)(v.protocol_version, v.hw_major, v.hw_minor, v.hw_variant,
                                           major, minor, revision, 0)
                else:
                    path, value = changes[f.kind]
                    axis.settings[path] = value(f)
                    axis.saved = dict(axis.settings)
                self.counts[f.kind] += 1
