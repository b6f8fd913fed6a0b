"""The simulator driven by a test acting as the host, over localcan and virtual."""

import math
import time

import can
import pytest

from omr_rt.canbus import cansimple as cs
from omr_rt.config import RobotConfig
from omr_rt.control.model import RobotModel
from firmware_sim.board import Boards

from simhost import (arm, heartbeat_of, open_host, request, send, start_sim, wait_for)

KINDS = ["localcan", "virtual"]


@pytest.fixture(params=KINDS)
def rig(request, channel):
    host = open_host(request.param, channel)
    sim = start_sim(request.param, channel)
    yield host, sim
    host.shutdown()
    sim.stop()


def test_state_machine_over_the_bus(rig):
    host, sim = rig
    assert heartbeat_of(host, 1, cs.AxisState.IDLE) is not None
    assert arm(host)
    send(host, 2, cs.Estop())
    hb = heartbeat_of(host, 2, cs.AxisState.IDLE, timeout=2)
    assert hb.axis_error & cs.AxisError.ESTOP_REQUESTED
    request(host, 2, cs.ErrorStatus.CMD)
    status = wait_for(host, lambda n, m, _: n == 2 and isinstance(m, cs.ErrorStatus))
    assert status.active_errors == cs.AxisError.ESTOP_REQUESTED
    # closed loop is refused while the error is active, accepted after Clear_Errors
    send(host, 2, cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL))
    hb = heartbeat_of(host, 2, timeout=2)
    assert hb.axis_state == cs.AxisState.IDLE and hb.procedure_result == cs.ProcedureResult.DISARMED
    assert arm(host, (2,))
    request(host, 2, cs.ErrorStatus.CMD)
    status = wait_for(host, lambda n, m, _: n == 2 and isinstance(m, cs.ErrorStatus))
    assert status.active_errors == 0


def test_watchdog_disarms_within_timeout_plus_one_period(rig):
    host, sim = rig
    assert arm(host, (0,))
    send(host, 0, cs.SetInputTorque(0.0))
    last_feed = time.monotonic()
    hb = heartbeat_of(host, 0, cs.AxisState.IDLE, timeout=2, error_mask=cs.AxisError.WATCHDOG_TIMER_EXPIRED)
    elapsed = time.monotonic() - last_feed
    assert hb is not None
    # timeout 0.1 s + heartbeat period 0.1 s, plus 100 ms for a loaded shared machine
    assert 0.1 <= elapsed <= 0.3


def test_encoder_rate_is_1khz_per_node(rig):
    host, sim = rig
    heartbeat_of(host, 0)
    counts = {0: 0, 1: 0, 2: 0}
    start = time.monotonic()
    while time.monotonic() - start < 1.0:
        msg = host.recv(0.05)
        if msg is not None and msg.arbitration_id & 0x1F == cs.EncoderEstimates.CMD:
            counts[msg.arbitration_id >> 5] += 1
    for node, n in counts.items():
        assert 900 <= n <= 1050, (node, n)


def test_equal_torques_turn_the_robot_in_place(channel):
    """tau = 0.05 N m on all wheels: x, y stay put, phi accelerates at 3 (L/r) tau / M33."""
    host, sim = open_host("localcan", channel), start_sim("localcan", channel, lockstep=True)
    try:
        assert arm(host, feed=False)  # lockstep: simulated time stands still, no watchdog
        steps, torque = 500, 0.05
        speeds = {}
        for _ in range(steps):
            for node in (0, 1, 2):
                send(host, node, cs.SetInputTorque(torque))
            got = {}
            while len(got) < 3:
                m = wait_for(host, lambda n, m, _: isinstance(m, cs.EncoderEstimates), timeout=5)
                assert m is not None
                got[len(got)] = m
            speeds = got
    finally:
        host.shutdown()
        summary = sim.stop()
    model = RobotModel.from_config(RobotConfig())
    r, L = 0.0625, 0.287
    phi_acc = 3 * L / r * torque / model.inertia_diagonal[2]
    t = steps * 0.001
    expected_wheel = L / r * phi_acc * t / (2 * math.pi)  # rev/s, identical on all wheels
    values = [m.vel_rev_s for m in speeds.values()]
    assert max(values) - min(values) < 1e-6
    assert values[0] == pytest.approx(expected_wheel, rel=0.01)
    assert abs(summary["pose"][0]) < 1e-6 and abs(summary["pose"][1]) < 1e-6
    assert summary["pose"][2] == pytest.approx(0.5 * phi_acc * t * t, rel=0.01)
    assert summary["torque_commands"] == 3 * steps


def lockstep_run(channel, steps=200):
    host, sim = open_host("localcan", channel), start_sim("localcan", channel, lockstep=True)
    frames = []
    try:
        assert arm(host, feed=False)
        for k in range(steps):
            for node in (0, 1, 2):
                send(host, node, cs.SetInputTorque(0.2 * math.sin(0.01 * k + node)))
            received = 0
            while received < 3:
                msg = host.recv(5)
                assert msg is not None
                frames.append((msg.arbitration_id, bytes(msg.data)))
                received += msg.arbitration_id & 0x1F == cs.EncoderEstimates.CMD
    finally:
        host.shutdown()
        sim.stop()
    return frames


def test_lockstep_is_deterministic(channel):
    first = lockstep_run(channel)
    second = lockstep_run(channel + "b")
    assert len(first) >= 600
    assert first == second


def test_malformed_burst_is_counted_and_survived(channel):
    host, sim = open_host("localcan", channel), start_sim("localcan", channel)
    try:
        assert arm(host, (0,))
        bad = []
        for _ in range(50):
            bad.append(can.Message(arbitration_id=(0 << 5) | 0x1F, data=b"", is_extended_id=False))  # unknown cmd
            bad.append(can.Message(arbitration_id=(9 << 5) | 0x0E, data=b"\0" * 4, is_extended_id=False))  # node 9
            bad.append(can.Message(arbitration_id=0x009 | (1 << 5), data=b"\0" * 3, is_extended_id=False))
            bad.append(can.Message(arbitration_id=0x00E, data=cs.SetInputTorque(float("nan")).encode(),
                                   is_extended_id=False))
            bad.append(can.Message(arbitration_id=0x00E, data=cs.SetInputTorque(float("inf")).encode(),
                                   is_extended_id=False))
            bad.append(can.Message(is_error_frame=True, arbitration_id=0x20000004, data=b"\0" * 8))
        for k, msg in enumerate(bad):  # paced: a flood would overrun the board's receive buffer
            host.send(msg)
            if k % 10 == 9:
                time.sleep(0.002)
        request(host, 1, cs.Heartbeat.CMD)  # still answering?
        assert heartbeat_of(host, 1, timeout=2) is not None
        # NaN torques do not feed the watchdog: node 0 still trips
        hb = heartbeat_of(host, 0, cs.AxisState.IDLE, timeout=2, error_mask=cs.AxisError.WATCHDOG_TIMER_EXPIRED)
        assert hb is not None
    finally:
        host.shutdown()
        summary = sim.stop()
    assert summary["invalid"] == 100  # unknown command + short payload
    assert summary["other_nodes"] == 50
    assert summary["rejected_torques"] == 100
    assert summary["error_frames"] == 50
    assert summary["watchdog_trips"] == 1


def test_boards_unit_torque_only_in_closed_loop_torque_mode():
    boards = Boards.create((0, 1, 2), torque_limit_nm=1.0, watchdog_timeout_s=0.0)
    set_torque = lambda node, t: boards.handle(*cs.encode(node, cs.SetInputTorque(t)), False, False, 0.0)  # noqa: E731
    set_torque(0, 0.5)
    assert boards.motor_torques() == (0.0, 0.0, 0.0)  # IDLE
    boards.handle(*cs.encode(0, cs.SetAxisState(8)), False, False, 0.0)
    set_torque(0, 0.5)
    assert boards.motor_torques() == (0.0, 0.0, 0.0)  # still POSITION mode
    boards.handle(*cs.encode(0, cs.SetControllerMode(1, 1)), False, False, 0.0)
    set_torque(0, 5.0)
    assert boards.motor_torques() == (1.0, 0.0, 0.0)  # clamped to the limit
    assert boards.run_watchdogs(100.0) == []  # timeout 0: watchdog off


class _QueuedBus:
    """A bus that hands the simulator the frames a test queued, with the bus timestamps it chose."""

    def __init__(self):
        self.inbox: list[can.Message] = []

    def recv(self, timeout=None):
        return self.inbox.pop(0) if self.inbox else None

    def send(self, msg, timeout=None):
        pass


def _armed_simulator():
    from omr_rt import config as config_mod
    from firmware_sim.process import Simulator

    bus = _QueuedBus()
    sim = Simulator(config_mod.from_dict({}), bus)
    for node in sim.node_ids:
        for message in (cs.SetControllerMode(cs.ControlMode.TORQUE_CONTROL, cs.InputMode.PASSTHROUGH),
                        cs.SetAxisState(cs.AxisState.CLOSED_LOOP_CONTROL)):
            frame_id, data = cs.encode(node, message)
            sim.receive(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), 0.0)
    assert all(a.state == cs.AxisState.CLOSED_LOOP_CONTROL for a in sim.boards.axes.values())
    return sim, bus


def _wheel_speed_after_a_torque_that_came(age_s: float) -> tuple[float, float]:
    """(the plant's time when the torque was taken [s], the wheel's speed at the tick [rad/s]): from
    rest, a Set_Input_Torque of 0.5 N m that reached the board ``age_s`` before the 1 ms tick."""
    sim, bus = _armed_simulator()
    node = sim.node_ids[0]
    frame_id, data = cs.encode(node, cs.SetInputTorque(0.5))
    bus.inbox.append(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                                 timestamp=time.time() - age_s))
    reached = sim._take_frames(0.001, 0.0, 0.001)
    sim._advance(0, 1, 0.001, reached, report_at_once=False)
    return reached, abs(sim.plant.wheel_speeds()[sim.wheel_of[node]])


def test_a_torque_acts_from_when_it_reached_the_board():
    """Real time: a torque that came 0.9 ms before the tick pushes the wheel for 0.9 ms of it, one
    that came 0.1 ms before for 0.1 ms (a real board's current loop applies it at once), so the delay
    from an estimate to its torque costs the tracking what it costs a real robot."""
    early_at, early = _wheel_speed_after_a_torque_that_came(0.0009)
    late_at, late = _wheel_speed_after_a_torque_that_came(0.0001)
    assert early_at == pytest.approx(0.0001, abs=5e-5) and late_at == pytest.approx(0.0009, abs=5e-5)
    assert late > 0 and early / late == pytest.approx(9.0, rel=0.25)


def test_a_torque_that_came_after_the_tick_being_computed_acts_in_its_own_step():
    """Real time, woken 2 ms late (the machine stalled the simulator): the late tick's estimate shows
    only what had reached the board by that tick; a torque that came 1.5 ms after it is kept and
    acts in the step it came in, from its arrival, as long as one that came 0.5 ms before a tick."""
    sim, bus = _armed_simulator()
    node = sim.node_ids[0]
    wheel = sim.wheel_of[node]
    frame_id, data = cs.encode(node, cs.SetInputTorque(0.5))
    bus.inbox.append(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                                 timestamp=time.time() - 0.0005))
    reached = sim._take_frames(0.003, 0.0, 0.001)  # the boards' clock at 3 ms; computing tick 1
    sim._advance(0, 1, 0.001, reached, report_at_once=False)
    assert reached == 0.0 and sim.plant.wheel_speeds()[wheel] == 0.0 and len(sim._later) == 1
    reached = sim._take_frames(0.0031, 0.001, 0.003)  # the next tick computed: 3 (the late one skipped 2)
    assert reached == pytest.approx(0.0025, abs=5e-5) and sim._later == []
    sim._advance(1, 3, 0.001, reached, report_at_once=False)
    _, half_a_millisecond = _wheel_speed_after_a_torque_that_came(0.0005)
    assert abs(sim.plant.wheel_speeds()[wheel]) == pytest.approx(half_a_millisecond, rel=0.1)

