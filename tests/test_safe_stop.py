"""The hardware component's retried writes and its safe stop, on a bus whose sends fail on cue."""

import struct
import time

import can
import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt.config import CanConfig
from omr_rt.daemon.hardware import OdriveAxes

ENOBUFS = "[Errno 105] No buffer space available"


class FlakyBus:
    """Sends fail while ``failing()`` says so, as a full SocketCAN TX queue does; the rest are kept."""

    def __init__(self, failing):
        self.failing = failing
        self.sent: list[tuple[int, bytes]] = []
        self.attempts = 0

    def send(self, msg, timeout=None):
        self.attempts += 1
        if self.failing(self.attempts):
            raise can.CanOperationError(ENOBUFS)
        self.sent.append((msg.arbitration_id, bytes(msg.data)))

    def recv(self, timeout=None):
        return None


def axes(bus, retries=2):
    return OdriveAxes(bus, CanConfig(), send_retries=retries)


def test_a_failed_send_is_retried_within_the_write():
    bus = FlakyBus(lambda n: n in (2, 3))  # the second frame fails twice, then goes
    hw = axes(bus)
    assert hw.write((0.1, 0.2, 0.3)) is True
    assert [ident for ident, _ in bus.sent] == [0x00E, 0x02E, 0x04E]  # each once, in order
    assert hw.send_errors == 2 and hw.send_failing_since is None and hw.tx == 3


def test_sends_failing_past_the_retries_are_timed_until_they_recover():
    failing = {"on": True}
    bus = FlakyBus(lambda n: failing["on"])
    hw = axes(bus, retries=2)
    before = time.monotonic()
    assert hw.write((0.1, 0.2, 0.3)) is False and hw.send_errors == 3  # 1 try + 2 retries
    assert before <= hw.send_failing_since <= time.monotonic() and hw.last_send_error == ENOBUFS
    time.sleep(0.02)
    assert hw.write((0.1, 0.2, 0.3)) is False and hw.send_failing_for() >= 0.02  # still counted from the first
    failing["on"] = False
    assert hw.write((0.1, 0.2, 0.3)) is True and hw.send_failing_for() == 0.0 and len(bus.sent) == 3


def decode(sent):
    out = []
    for ident, data in sent:
        node, cmd = cs.split_id(ident)
        value = struct.unpack_from("<f", data)[0] if cmd == cs.SetInputTorque.CMD else struct.unpack_from("<I", data)[0] \
            if cmd == cs.SetAxisState.CMD else None
        out.append((node, cmd, value))
    return out


def test_the_safe_stop_sends_zero_torque_then_idle_to_every_axis():
    bus = FlakyBus(lambda n: False)
    assert axes(bus).safe_stop(1.0) == []
    T, S = cs.SetInputTorque.CMD, cs.SetAxisState.CMD
    assert decode(bus.sent) == [(0, T, 0.0), (1, T, 0.0), (2, T, 0.0), (0, S, 1), (1, S, 1), (2, S, 1)]


def test_the_safe_stop_goes_on_past_failing_frames_and_retries_them():
    # the bus is gone for the first 30 ms of the stop, then comes back
    start = time.monotonic()
    bus = FlakyBus(lambda n: time.monotonic() - start < 0.03)
    hw = axes(bus)
    assert hw.safe_stop(1.0) == []
    assert time.monotonic() - start >= 0.03
    T, S = cs.SetInputTorque.CMD, cs.SetAxisState.CMD
    assert decode(bus.sent)[-6:] == [(0, T, 0.0), (1, T, 0.0), (2, T, 0.0), (0, S, 1), (1, S, 1), (2, S, 1)]
    assert bus.attempts > 6 and hw.send_errors == bus.attempts - len(bus.sent)


def test_one_failing_frame_does_not_keep_the_others_from_the_boards():
    # only node 1's zero torque fails, for good: nodes 0 and 2 are stopped, node 1 is reported
    bus = FlakyBus(lambda n: False)
    hw = axes(bus)
    real_send = bus.send

    def send(msg, timeout=None):
        if msg.arbitration_id == 0x02E:
            bus.attempts += 1
            raise can.CanOperationError(ENOBUFS)
        real_send(msg)

    bus.send = send
    start = time.monotonic()
    assert hw.safe_stop(0.05) == [1]
    assert 0.05 <= time.monotonic() - start < 0.5
    sent = decode(bus.sent)
    assert (0, cs.SetInputTorque.CMD, 0.0) in sent and (2, cs.SetAxisState.CMD, 1) in sent
    assert (1, cs.SetAxisState.CMD, 1) in sent  # IDLE is tried even though its zero torque failed


def test_estop_follows_when_asked():
    bus = FlakyBus(lambda n: False)
    assert axes(bus).safe_stop(1.0, estop=True) == []
    assert [ident for ident, _ in bus.sent][-3:] == [0x002, 0x022, 0x042]


@pytest.mark.parametrize("retries", [0, 1, 5])
def test_retries_are_bounded_by_the_config(retries):
    bus = FlakyBus(lambda n: True)
    hw = axes(bus, retries)
    assert hw.write((0.0, 0.0, 0.0)) is False and hw.send_errors == retries + 1
