"""CAN bus load of a configuration, worst case (classical CAN, 11-bit ids).

A data frame with n bytes is 44 + 8n bits, plus 3 bits of interframe space,
plus at most one stuff bit per 4 bits of its 34 + 8n stuffable bits:
bits(n) = 47 + 8n + floor((33 + 8n) / 4); 135 bits for 8 bytes, 95 for 4.
"""

from __future__ import annotations

from dataclasses import dataclass

WARN_LOAD = 0.70
MAX_LOAD = 1.00


def frame_bits(data_bytes: int) -> int:
    return 47 + 8 * data_bytes + (33 + 8 * data_bytes) // 4


@dataclass(frozen=True)
class Budget:
    bits_per_tick: float
    bits_per_second: float
    bitrate: int

    @property
    def load(self) -> float:
        return self.bits_per_second / self.bitrate

    def describe(self) -> str:
        return (f"CAN bus load {self.load:.1%} of {self.bitrate / 1e6:g} Mbit/s "
                f"({self.bits_per_tick:.0f} bits per tick, worst-case bit stuffing)")


def bus_budget(config) -> Budget:
    """Encoder estimates and heartbeats at the boards' periods, torque commands at the loop rate."""
    rate = config.daemon.rate_hz
    boards = config.firmware_sim
    axes = len(config.can.node_ids)
    per_second = axes * rate * frame_bits(config.can.torque_frame_bytes)
    if boards.encoder_period_s:
        per_second += axes / boards.encoder_period_s * frame_bits(8)
    if boards.heartbeat_period_s:
        per_second += axes / boards.heartbeat_period_s * frame_bits(8)
    return Budget(per_second / rate, per_second, config.can.bitrate)
