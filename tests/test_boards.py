"""The boards' pure parts: the pre-flight's verdicts, the settings table, the [safety] limits, the
telemetry poller, flat endpoints, and firmware-sim's boards (settings by RxSdo, versions, physics)."""

import json
import math
import struct

import pytest

from omr_rt import config as config_mod
from omr_rt.boards import judge
from omr_rt.boards.board_settings import (LIMITER, VEL_GAIN, VEL_LIMIT, WATCHDOG, WATCHDOG_TIMEOUT, judge_settings,
                                         wanted_settings)
from omr_rt.boards.endpoints import parse_endpoints
from omr_rt.boards.limits import BoardLimits
from omr_rt.boards.poller import MAX_PER_CALL, TelemetryPoller
from omr_rt.boards.telemetry import BoardReports
from omr_rt.canbus import cansimple as cs
from omr_rt.errors import ConfigError
from firmware_sim import settings as sim_settings
from firmware_sim.board import Boards
from firmware_sim.electrics import Electrics
from firmware_sim.faults import FaultInjector, parse_fault
from firmware_sim.plant import Plant, plant_units
from omr_rt.control.model import RobotModel

CONFIG = config_mod.from_dict({})


def verdicts(lines):
    return [(line.check, line.verdict) for line in lines]


# -- the pre-flight's verdicts ------------------------------------------------------------------------

def test_encoder_period_is_refused_where_the_loss_monitor_would_fault():
    assert verdicts(judge.encoder_period(1, 0.0011, 0.001, 0.1)) == [("encoder period", "ok")]
    assert verdicts(judge.encoder_period(1, 0.0015, 0.001, 0.1)) == [("encoder period", "warn")]  # 33 % fewer
    slow = judge.encoder_period(1, 0.010, 0.001, 0.1)[0]  # ODrive's default 10 ms
    assert slow.verdict == "refuse" and "90%" in slow.detail and "encoder_msg_rate_ms = 1" in slow.detail
    off = judge.encoder_period(1, math.inf, 0.001, 0.1)[0]
    assert off.verdict == "refuse" and off.value == "no estimates"
    assert judge.encoder_period(1, 0.2, 0.1, 0.1)[0].detail.startswith("longer than [daemon] max_encoder_age_s")
    assert judge.encoder_period(1, None, 0.001, 0.1)[0].verdict == "info"  # lockstep


def test_firmware_below_0_6_and_unknown_protocols_are_refused():
    assert verdicts(judge.firmware(0, cs.GetVersion(2, 5, 2, 0, 0, 6, 10))) == [("firmware", "ok")]
    old = judge.firmware(0, cs.GetVersion(2, 3, 6, 56, 0, 5, 6))
    assert verdicts(old) == [("firmware", "refuse")] and "0.6 or newer" in old[0].detail
    assert ("protocol", "refuse") in verdicts(judge.firmware(0, cs.GetVersion(3, 5, 2, 0, 0, 6, 10)))
    assert verdicts(judge.firmware(0, None)) == [("firmware", "refuse")]


def test_presence_refuses_silence_and_two_boards_on_one_id():
    assert judge.presence(2, 0, 1, 0)[0].verdict == "refuse"
    two = judge.presence(2, 2, 1, 5)[0]
    assert two.verdict == "refuse" and "two boards answer this node id" in two.detail
    assert judge.presence(2, 2, 2, 5)[0].verdict == "ok"  # asked twice, answered twice


def test_errors_are_named():
    line = judge.errors(1, 0, cs.AxisError.WATCHDOG_TIMER_EXPIRED)[0]
    assert (line.verdict, line.value) == ("info", "active NONE, disarm reason WATCHDOG_TIMER_EXPIRED")
    assert judge.errors(1, 0x200, 0x200)[0].value == "active DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE"


def test_telemetry_past_a_stop_level_refuses_to_arm():
    board = BoardReports([0])[0]
    board.bus_voltage_v, board.fet_temperature_c, board.motor_temperature_c = 17.5, 85.0, 30.0
    assert verdicts(judge.telemetry(0, board, CONFIG.safety)) == [
        ("bus voltage", "refuse"), ("FET temperature", "warn"), ("motor temperature", "ok")]


def test_bus_load_warns_above_70_percent():
    assert [judge.bus_load(x, 1.0, 1_000_000)[0].verdict for x in (0.5, 0.75, 1.2, None)] == \
        ["ok", "warn", "refuse", "info"]


# -- the settings table ---------------------------------------------------------------------------------

def test_wanted_settings_follow_the_config():
    wanted = wanted_settings(CONFIG)
    assert wanted["axis0.config.can.encoder_msg_rate_ms"] == 1 and wanted["axis0.config.can.heartbeat_msg_rate_ms"] == 100
    assert wanted[WATCHDOG] is True and wanted[WATCHDOG_TIMEOUT] == 0.1 and wanted[LIMITER] is False
    assert wanted["axis0.config.can.torques_msg_rate_ms"] == 0  # polled by default
    cyclic = config_mod.from_dict({"boards": {"telemetry": "cyclic", "telemetry_rate_hz": 20}})
    assert wanted_settings(cyclic)["axis0.config.can.torques_msg_rate_ms"] == 50


def test_settings_judged():
    good = dict(wanted_settings(CONFIG), **{"axis0.config.motor.torque_constant": 0.8,
                                            "axis0.config.motor.current_soft_max": 25.0,
                                            "axis0.controller.config.vel_limit": 10.0})
    assert all(v == "ok" for _, v in verdicts(judge_settings(0, good, CONFIG)))
    bad = dict(good, **{WATCHDOG: False, LIMITER: True, "axis0.config.can.encoder_msg_rate_ms": 10,
                        "axis0.config.motor.current_soft_max": 10.0})
    got = dict(verdicts(judge_settings(0, bad, CONFIG)))
    assert got == {"watchdog": "refuse", "torque-mode velocity limiter": "refuse", "encoder estimates rate": "refuse",
                   "heartbeats rate": "ok", "torque limit": "warn"}  # 10 A x 0.8 = 8 N m < 15 N m
    assert dict(verdicts(judge_settings(0, dict(good, **{WATCHDOG_TIMEOUT: 1.0}), CONFIG)))["watchdog"] == "warn"


# -- the limits -------------------------------------------------------------------------------------------

def test_limits_warn_then_stop_once_each_as_the_voltage_falls():
    reports = BoardReports([0, 1])
    limits = BoardLimits(CONFIG.safety)
    seen = []
    for volts in (24.0, 21.0, 19.5, 19.4, 19.3, 17.9, 17.0, 16.0, 21.0, 19.0, 19.0):
        reports.take(1, cs.BusVoltageCurrent(volts, 1.0), 0.0)
        seen.append([(level, text.split(":")[1].strip()) for level, text in limits.check(reports)])
    # two samples in a row past a level: one corrupt frame is not a low battery
    assert seen == [[], [], [], [("warning", "bus voltage 19.40 V below 20 V ([safety] bus_voltage_warn_v)")], [],
                    [], [("stop", "bus voltage 17.00 V below 18 V ([safety] bus_voltage_stop_v)")], [], [], [],
                    [("warning", "bus voltage 19.00 V below 20 V ([safety] bus_voltage_warn_v)")]]
    for _ in range(2):  # a step past both levels: the warning first, then the stop
        reports.take(0, cs.BusVoltageCurrent(15.0, 1.0), 0.0)
        levels = [level for level, _ in limits.check(reports)]
    assert levels == ["warning", "stop"]
    assert limits.check(reports) == []  # nothing new: nothing said


def test_torque_shortfall_counts_samples_in_a_row():
    safety = config_mod.from_dict({"safety": {"torque_shortfall_warn_nm": 0.1, "torque_shortfall_stop_nm": 0.2,
                                              "torque_shortfall_samples": 3}}).safety
    reports, limits = BoardReports([0]), BoardLimits(safety)
    levels = []
    for target, estimate in [(0.5, 0.35), (0.5, 0.35), (0.5, 0.5), (0.5, 0.35), (0.5, 0.2), (0.5, 0.2),
                             (0.5, 0.2), (0.5, 0.2)]:
        reports.take(0, cs.GetTorques(target, estimate), 0.0)
        levels.append([level for level, _ in limits.check(reports)])
    # 0.15 short twice, then fine (the count restarts), then 0.15, 0.3, 0.3: warn at the third in a row;
    # 0.3 three times in a row: the stop
    assert levels == [[], [], [], [], [], ["warning"], ["stop"], []]


def test_implausible_telemetry_is_not_taken():
    """A babbling node's random payloads on a telemetry id: not a board's report."""
    reports, limits = BoardReports([1]), BoardLimits(CONFIG.safety)
    for message in (cs.GetTemperature(7.3e32, 30.0), cs.GetTemperature(math.nan, 30.0), cs.BusVoltageCurrent(-3.0, 1.0),
                    cs.BusVoltageCurrent(1e9, 1.0)):
        reports.take(1, message, 0.0)
    board = reports[1]
    assert board.implausible == 4 and board.received == 0 and math.isnan(board.fet_temperature_c)
    reports.take(1, cs.GetTemperature(40.0, 30.0), 0.0)
    assert (board.fet_temperature_c, board.implausible, board.received) == (40.0, 4, 1)
    assert limits.check(reports) == []


# -- the poller -------------------------------------------------------------------------------------------

def test_poller_spreads_requests_and_skips_after_a_stall():
    poller = TelemetryPoller([0, 1, 2], 10.0)
    assert poller.interval_s == pytest.approx(1 / 180)
    asked = [pair for k in range(1000) for pair in poller.due(k * 0.001)]  # one second of 1 ms ticks
    assert len(asked) == 180 and all(asked.count(p) == 10 for p in set(asked))
    assert len(poller.due(10.0)) == MAX_PER_CALL and poller.due(10.0 + 0.001) == []  # no burst after a stall
    assert TelemetryPoller([0], 0.0).due(5.0) == []


# -- flat endpoints --------------------------------------------------------------------------------------

def test_flat_endpoints_round_trip_and_bad_files():
    data = sim_settings.flat_endpoints("0.6.10", "5.2.0")
    endpoints = parse_endpoints(json.loads(json.dumps(data)))
    e = endpoints[WATCHDOG_TIMEOUT]
    assert (e.id, e.type) == (sim_settings.IDS[WATCHDOG_TIMEOUT], "float")
    assert e.unpack(e.pack(0.1)) == struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert endpoints[WATCHDOG].pack(True) == b"\x01"
    for bad, says in (([], "no \"endpoints\""), ({"endpoints": {}}, "no \"fw_version\""),
                      ({"fw_version": "0.6.10", "hw_version": "x", "endpoints": {"a": {"type": "float"}}}, "no integer id")):
        with pytest.raises(ConfigError, match=says):
            parse_endpoints(bad)


def test_the_shipped_endpoints_fixture_is_firmware_sims():
    from pathlib import Path

    shipped = json.loads((Path(__file__).parent / "fixtures" / "flat_endpoints-firmware-sim.json").read_text())
    assert shipped == sim_settings.flat_endpoints("0.6.10", "5.2.0")


# -- firmware-sim's boards ---------------------------------------------------------------------------------

def sim_boards(config=CONFIG):
    boards = Boards.create((0, 1, 2), 20.0, 0.1)
    for node, axis in boards.axes.items():
        axis.settings = sim_settings.initial_settings(config, node)
        axis.saved = dict(axis.settings)
    return boards


def sdo(boards, node, opcode, path, value=b""):
    endpoint = parse_endpoints(sim_settings.flat_endpoints("0.6.10", "5.2.0"))[path]
    frame_id, data = cs.encode(node, cs.RxSdo(opcode, endpoint.id, endpoint.pack(value) if value != b"" else b""))
    answers = boards.handle(frame_id, data, False, False, 0.0)
    return [endpoint.unpack(a.value) for _, a in answers]


def test_settings_by_rxsdo_are_kept_over_a_save_and_lost_over_a_plain_reboot():
    boards = sim_boards()
    assert sdo(boards, 1, cs.SdoOpcode.READ, WATCHDOG) == [True]
    assert sdo(boards, 1, cs.SdoOpcode.WRITE, WATCHDOG, False) == []  # 0.6.10: no confirmation
    assert sdo(boards, 1, cs.SdoOpcode.READ, WATCHDOG) == [False]
    boards.handle(*cs.encode(1, cs.Reboot(cs.RebootAction.REBOOT)), False, False, 0.0)
    assert sdo(boards, 1, cs.SdoOpcode.READ, WATCHDOG) == [True]  # not saved
    sdo(boards, 1, cs.SdoOpcode.WRITE, WATCHDOG, False)
    boards.handle(*cs.encode(1, cs.Reboot(cs.RebootAction.SAVE_CONFIGURATION)), False, False, 0.0)
    assert sdo(boards, 1, cs.SdoOpcode.READ, WATCHDOG) == [False] and boards.axes[1].state == cs.AxisState.IDLE


def test_get_version_answers_an_rtr_or_an_empty_data_frame():
    boards = sim_boards()
    ident = cs.arbitration_id(2, cs.GetVersion.CMD)
    assert boards.handle(ident, b"", True, False, 0.0) == boards.handle(ident, b"", False, False, 0.0) == \
        [(2, boards.axes[2].version)]


def test_misconfigurations_are_the_saved_settings():
    boards = sim_boards()
    FaultInjector([parse_fault("encoder-slow:node=1"), parse_fault("watchdog-off:node=2"),
                   parse_fault("old-firmware:node=0,version=0.5.6")]).misconfigure(boards)
    assert boards.axes[1].rate_ms(cs.EncoderEstimates.CMD) == 10 and boards.axes[0].rate_ms(cs.EncoderEstimates.CMD) == 1
    assert boards.axes[2].saved[WATCHDOG] is False and boards.axes[0].version.fw_version == "0.5.6"


def electrics_with(faults=(), config=CONFIG):
    boards = sim_boards(config)
    model = RobotModel.from_config(config.robot)
    plant = Plant(model, plant_units(1.0, (1, 1, 1)), config.firmware_sim)
    electrics = Electrics(config.firmware_sim.power, (0, 1, 2), {0: 0, 1: 1, 2: 2}, FaultInjector(faults))
    for axis in boards.axes.values():
        axis.request_state(cs.AxisState.CLOSED_LOOP_CONTROL, 0.0)
        axis.control_mode = cs.ControlMode.TORQUE_CONTROL
    return boards, plant, electrics


def test_the_physics_iq_power_bus_sag_and_heat():
    boards, plant, electrics = electrics_with()
    p = CONFIG.firmware_sim.power
    for axis, torque in zip(boards.axes.values(), (2.0, -1.0, 0.5)):
        axis.torque_setpoint_nm = torque
    for k in range(100):
        electrics.step(boards, plant, 0.001, (k + 1) * 0.001)
    board = electrics.boards[0]
    assert board.iq_a == pytest.approx(2.0 / p.torque_constant_nm_per_a, rel=1e-12)
    speed = plant.motor_speed(0) * 2 * math.pi
    assert board.mechanical_power_w == pytest.approx(2.0 * speed, rel=1e-9)
    assert board.electrical_power_w == pytest.approx(board.mechanical_power_w + board.iq_a ** 2 * p.phase_resistance_ohm)
    total = sum(b.bus_current_a for b in electrics.boards.values())
    assert electrics.bus_voltage_v == pytest.approx(p.supply_voltage_v - p.source_resistance_ohm * total, rel=1e-9)
    heat = board.iq_a ** 2 * p.phase_resistance_ohm * p.motor_thermal_resistance_c_per_w
    expected = p.ambient_c + heat * (1 - math.exp(-0.1 / p.motor_thermal_time_constant_s))
    assert board.motor_temperature_c == pytest.approx(expected, rel=1e-6)
    report = electrics.report(0, cs.GetTorques.CMD)
    assert (report.torque_target_nm, report.torque_estimate_nm) == (2.0, 2.0)


def test_the_torque_mode_velocity_limiter_clamps_to_the_room_left_below_vel_limit():
    """ODrive's limiter (the vel-limiter misconfiguration): the torque is held inside
    [(-vel_limit - v) vel_gain, (vel_limit - v) vel_gain], v the motor's speed [rev/s]; off (the
    config's setting), the motor delivers the setpoint."""
    boards, plant, electrics = electrics_with()
    boards.axes[0].settings.update({LIMITER: True, VEL_LIMIT: 5.0, VEL_GAIN: 0.2})  # 1 N m at rest
    for axis in boards.axes.values():
        axis.torque_setpoint_nm = 2.0
    assert electrics.motor_torques(boards, plant, 0.0) == [pytest.approx(1.0, abs=1e-12), 2.0, 2.0]
    boards.axes[0].torque_setpoint_nm = -2.0
    assert electrics.motor_torques(boards, plant, 0.0)[0] == pytest.approx(-1.0, abs=1e-12)
    boards.axes[0].torque_setpoint_nm = 0.5  # inside the room: untouched
    assert electrics.motor_torques(boards, plant, 0.0)[0] == 0.5
    boards.axes[0].torque_setpoint_nm = 2.0
    for k in range(200):  # spin up: the room above shrinks as the motor speeds up
        electrics.step(boards, plant, 0.001, (k + 1) * 0.001)
    v = plant.motor_speed(0)
    assert v > 0.05
    assert electrics.motor_torques(boards, plant, 0.2)[0] == pytest.approx((5.0 - v) * 0.2, rel=1e-12)


def test_the_watchdog_fires_only_where_enable_watchdog_is_set():
    """Armed and not fed for longer than watchdog_timeout: the board with enable_watchdog trips to
    IDLE with WATCHDOG_TIMER_EXPIRED, once; the one with it off (the watchdog-off misconfiguration)
    keeps its torque, as a real ODrive does."""
    boards, _, _ = electrics_with()
    for axis in boards.axes.values():
        axis.torque_setpoint_nm = 0.3
    boards.axes[2].settings[WATCHDOG] = False
    assert boards.run_watchdogs(0.1) == []  # at the timeout, not past it
    assert boards.run_watchdogs(0.1001) == [0, 1]
    assert boards.run_watchdogs(5.0) == [] and boards.counters.watchdog_trips == 2
    for node in (0, 1):
        axis = boards.axes[node]
        assert axis.state == cs.AxisState.IDLE and axis.errors == cs.AxisError.WATCHDOG_TIMER_EXPIRED
        assert axis.applied_torque() == 0.0
    assert boards.axes[2].armed and boards.axes[2].applied_torque() == 0.3


def test_a_sagging_supply_trips_the_boards_and_a_weak_motor_delivers_less():
    boards, plant, electrics = electrics_with([parse_fault("undervoltage:rate=10,to=5"),
                                               parse_fault("torque-limit:node=1,limit=0.1")])
    boards.axes[1].torque_setpoint_nm = 0.5  # the others hold zero: the bus barely sags
    tripped_at, weak = None, None
    for k in range(2000):
        now = (k + 1) * 0.001
        electrics.step(boards, plant, 0.001, now)
        if k == 500:
            weak = electrics.report(1, cs.GetTorques.CMD)
        if tripped_at is None and not boards.axes[0].armed:
            tripped_at = now
    assert (weak.torque_target_nm, weak.torque_estimate_nm) == (0.5, 0.1)
    assert all(axis.errors == cs.AxisError.DC_BUS_UNDER_VOLTAGE for axis in boards.axes.values())
    assert tripped_at == pytest.approx((24.0 - 12.0) / 10.0, abs=0.005)  # the supply at the 12 V trip level
    assert electrics.report(1, cs.GetTorques.CMD).torque_estimate_nm == 0.0  # disarmed


def test_the_boards_report_of_a_log():
    from omr_rt.analysis.boards_report import BoardsReport

    report = BoardsReport()
    for t, volts, amps, motor in ((0.0, 24.0, 1.0, 30.0), (0.1, 23.0, 2.0, 31.0), (0.2, 22.0, None, 33.0)):
        report.add({"t": t, "node": 1, "bus_voltage_v": volts, "bus_current_a": amps, "fet_temperature_c": 40.0,
                    "motor_temperature_c": motor})
    result = report.result()
    assert (result["min_bus_voltage_v"], result["peak_bus_current_a"], result["peak_motor_temperature_c"]) == \
        (22.0, 2.0, 33.0)
    assert result["energy_j"] == pytest.approx(0.1 * (24.0 + 46.0) / 2)  # the trapezoid of V x I, where both came
    assert BoardsReport().result() is None


from hypothesis import given, strategies as st  # noqa: E402

periods = st.one_of(st.none(), st.just(math.inf), st.floats(0.0, 10.0))


@given(periods, st.floats(1e-4, 1.0), st.floats(1e-3, 1.0), st.floats(0.01, 1.0))
def test_every_measured_period_gets_one_verdict(measured, expected, limit, loss):
    """No measurement (zero, two boards' frames at one instant, none at all) makes the judging raise."""
    for lines in (judge.encoder_period(0, measured, expected, limit, loss), judge.heartbeat_period(0, measured, expected, limit)):
        assert len(lines) == 1 and lines[0].verdict in judge.VERDICTS


def test_a_boards_log_record_names_each_value_as_the_reports_do():
    from omr_rt.boards.telemetry import TELEMETRY_FIELDS
    from omr_rt.logs.layout import board_message

    board = BoardReports([2])[2]
    for k, name in enumerate(TELEMETRY_FIELDS[:-2]):
        setattr(board, name, float(k + 1))
    board.active_errors, board.disarm_reason = cs.AxisError.DC_BUS_UNDER_VOLTAGE, 0
    message = board_message(1.5, 2, tuple(board.values().values()))
    assert {name: message[name] for name in TELEMETRY_FIELDS} == board.values()
    assert (message["errors"], message["disarm"], message["node"], message["t"]) == ("DC_BUS_UNDER_VOLTAGE", "NONE", 2, 1.5)
    assert board_message(0.0, 0, tuple(BoardReports([0])[0].values().values()))["bus_voltage_v"] is None  # NaN: null
