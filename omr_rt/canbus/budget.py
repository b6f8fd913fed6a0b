"""CAN bus load, worst case (classical CAN, 11-bit ids): pure arithmetic.

A data frame with n bytes is 44 + 8n bits, plus 3 bits of interframe space,
plus at most one stuff bit per 4 bits of its 34 + 8n stuffable bits:
bits(n) = 47 + 8n + floor((33 + 8n) / 4); 135 bits for 8 bytes, 95 for 4.
A bus carries flows: (what, frames per second, data bytes per frame).
"""

from __future__ import annotations

from dataclasses import dataclass

WARN_LOAD = 0.70
MAX_LOAD = 1.00


def frame_bits(data_bytes: int) -> int:
    return 47 + 8 * data_bytes + (33 + 8 * data_bytes) // 4


@dataclass(frozen=True)
class Flow:
    what: str
    frames_per_s: float
    data_bytes: int

    @property
    def bits_per_s(self) -> float:
        return self.frames_per_s * frame_bits(self.data_bytes)


@dataclass(frozen=True)
class Budget:
    flows: tuple[Flow, ...]
    bitrate: int
    rate_hz: float  # the control loop's rate, for bits per tick

    @property
    def bits_per_second(self) -> float:
        return sum(f.bits_per_s for f in self.flows)

    @property
    def bits_per_tick(self) -> float:
        return self.bits_per_second / self.rate_hz

    @property
    def load(self) -> float:
        return self.bits_per_second / self.bitrate

    def describe(self) -> str:
        return (f"CAN bus load {self.load:.1%} of {self.bitrate / 1e6:g} Mbit/s "
                f"({self.bits_per_tick:.0f} bits per tick, worst-case bit stuffing)")


def bus_budget(bitrate: int, rate_hz: float, flows) -> Budget:
    return Budget(tuple(flows), bitrate, rate_hz)
