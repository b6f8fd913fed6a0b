"""The hardware layer's judgement of encoder estimates, on the clock it is given."""

import math
import time

import can
import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt.config import CanConfig
from omr_rt.daemon.hardware import OdriveAxes


class NoBus:
    def send(self, msg):
        raise AssertionError("must not send")


def feed(hw, times, vel=0.64, step=0.001):
    """A wheel turning at vel rev/s, one estimate per step, handled at the given times."""
    for k, now in enumerate(times):
        frame_id, data = cs.encode(0, cs.EncoderEstimates(vel * k * step, vel))
        hw.handle(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), now)


def test_estimates_one_step_apart_on_simulated_time_are_all_accepted():
    hw = OdriveAxes(NoBus(), CanConfig(), encoder_period_s=0.001)
    feed(hw, [k * 0.001 for k in range(500)])
    assert hw.axes[0].encoder_count == 500 and hw.inconsistent == 0


def test_estimates_spaced_by_a_slow_host_are_accepted():
    """A lockstep slower than real time: 10 ms of wall time per 1 ms step."""
    hw = OdriveAxes(NoBus(), CanConfig(), encoder_period_s=0.001)
    feed(hw, [k * 0.010 for k in range(500)], vel=3.0)
    assert hw.inconsistent == 0 and hw.axes[0].encoder_count == 500


def test_a_second_source_is_rejected_every_time():
    hw = OdriveAxes(NoBus(), CanConfig(), encoder_period_s=0.001)
    for k in range(200):
        for offset in (0.0, 0.3):  # the genuine board, then one reporting 0.3 rev away
            frame_id, data = cs.encode(0, cs.EncoderEstimates(0.64 * k * 0.001 + offset, 0.64))
            hw.handle(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), k * 0.001)
    assert hw.inconsistent == 200 and hw.axes[0].encoder_count == 200
    assert hw.axes[0].wheel_angle_rad < 0.2 * 6.3  # the genuine track, never the spoofed one


def test_a_queue_of_estimates_after_a_stall_is_accepted():
    hw = OdriveAxes(NoBus(), CanConfig(), encoder_period_s=0.001)
    times = [k * 0.001 for k in range(100)] + [0.150] * 50 + [0.150 + k * 0.001 for k in range(1, 100)]
    feed(hw, times)
    assert hw.inconsistent == 0


def test_a_jump_after_a_gap_costs_one_estimate():
    hw = OdriveAxes(NoBus(), CanConfig(), encoder_period_s=0.001)
    feed(hw, [k * 0.001 for k in range(10)])
    for k, pos in enumerate((5.0, 5.001, 5.002)):  # the wheel was moved by hand while unpowered
        frame_id, data = cs.encode(0, cs.EncoderEstimates(pos, 0.64))
        hw.handle(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), 0.5 + k * 0.001)
    assert hw.inconsistent == 1 and hw.axes[0].encoder_count == 12


def _bus_pair(channel, interface):
    return can.Bus(interface=interface, channel=channel), can.Bus(interface=interface, channel=channel)


@pytest.mark.parametrize("interface", ["localcan", "virtual"])
def test_read_and_write_move_whole_ticks_of_frames_with_records_or_messages(channel, interface):
    """localcan takes the record path (no can.Message), virtual the python-can one: the same taps."""
    board, host_bus = _bus_pair(channel, interface)
    taps = []
    hw = OdriveAxes(host_bus, CanConfig(), tap=lambda direction, records, stamp: taps.append((direction, records)))
    assert hw.uses_records == (interface == "localcan")
    try:
        for node in (0, 1, 2):
            frame_id, data = cs.encode(node, cs.EncoderEstimates(0.25 * node, 0.5))
            board.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        time.sleep(0.05)
        hw.read()
        assert [(d, len(r)) for d, r in taps] == [(0, 3)]
        assert [round(a.wheel_angle_rad, 6) for a in hw.feedback] == [round(0.25 * n * 2 * math.pi, 6)
                                                                        for n in (0, 1, 2)]
        hw.write((0.5, -1.0, 2.0))
        assert taps[-1][0] == 1 and [r[0] for r in taps[-1][1]] == [0x00E, 0x02E, 0x04E]
        got = [board.recv(1.0) for _ in range(3)]
        assert [cs.decode(m.arbitration_id, bytes(m.data))[1].torque_nm for m in got] == [0.5, -1.0, 2.0]
        assert hw.rx == 3 and hw.tx == 3
    finally:
        board.shutdown()
        host_bus.shutdown()


@pytest.mark.parametrize("interface", ["localcan", "virtual"])
def test_an_fd_frame_with_an_odrive_id_is_foreign(channel, interface):
    """ODrive boards send classical frames only: an FD frame is not theirs, even with their id
    and a valid payload, on the record path (localcan) and the message path (virtual) alike."""
    board, host_bus = _bus_pair(channel, interface)
    hw = OdriveAxes(host_bus, CanConfig())
    try:
        for node, fd in ((0, True), (1, False), (2, True)):
            frame_id, data = cs.encode(node, cs.EncoderEstimates(0.5, 0.25))
            board.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=fd,
                                   bitrate_switch=fd))
        time.sleep(0.05)
        hw.read()
        assert (hw.rx, hw.foreign, hw.invalid) == (3, 2, 0)
        assert hw.encoder_counts() == (0, 1, 0)
    finally:
        board.shutdown()
        host_bus.shutdown()
