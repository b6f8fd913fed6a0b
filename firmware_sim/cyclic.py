"""Which cyclic messages the boards send in a step: per board, at the rates its settings say.

ODrive sends each cyclic message at its own ``<axis>.config.can.<name>_msg_rate_ms``
(0: not sent), on its 1 ms tick. In lockstep a step is one tick of
``lockstep_step_s``, and the encoder estimates go out every step (the host
waits for them). Pure.
"""

from __future__ import annotations

from omr_rt.canbus import cansimple as cs

from .settings import RATE_SETTINGS

# the order they go out in one step: estimates first (the host's tick waits for them), then the rest
ORDER = (cs.EncoderEstimates.CMD, cs.Heartbeat.CMD) + tuple(c for c in RATE_SETTINGS if c not in (0x09, 0x01))


def schedule(boards, step_s: float, lockstep: bool) -> list[tuple[int, int, int]]:
    """(node, cmd, every n ticks) of the cyclic messages, in sending order; kept until the boards'
    settings change (``Boards.settings_version``)."""
    key = (boards.settings_version, step_s, lockstep)
    cached = getattr(boards, "_schedule", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    entries = []
    for cmd in ORDER:
        for node, axis in boards.axes.items():
            rate_ms = axis.rate_ms(cmd)
            if rate_ms:
                every = 1 if lockstep and cmd == cs.EncoderEstimates.CMD else max(1, round(rate_ms / 1000.0 / step_s))
                entries.append((node, cmd, every))
    boards._schedule = (key, entries)
    return entries


def due(boards, start: int, end: int, step_s: float, lockstep: bool) -> list[tuple[int, int]]:
    """(node, cmd) of the cyclic messages due in the ticks start+1 .. end, in sending order."""
    # a multiple of ``every`` in start+1 .. end
    return [(node, cmd) for node, cmd, every in schedule(boards, step_s, lockstep) if end // every > start // every]
