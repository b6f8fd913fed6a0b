"""Live tuning: set-parameter's wire shape, the command server's checks (the config's own rule and
condition (14) for what runs), and a shaped motion re-planned within new bounds (hypothesis)."""

import dataclasses

import pytest
from hypothesis import given, settings, strategies as st

from omr_rt import config as config_mod
from omr_rt.commands.parameters import Tuning, bounds_refusal, controller_values, tuned
from omr_rt.commands.protocol import APPLIED, CommandError, Status, pack, parse, unpack
from omr_rt.control.motion import Motion
from omr_rt.control.shaper import ShapingLimits

PAPER = config_mod.from_dict({"daemon": {"on_start": "hold"}}, "<paper>")
CIRCLE = config_mod.from_dict({"daemon": {"on_start": "hold"}, "trajectory": {"name": "circle"}}, "<circle>")


def status(state="HOLD", source="hold", velocity=(0.0, 0.0, 0.0)):
    return Status(state, source, None, (0, 0, 0), velocity, (0, 0, 0), velocity, 1.0, 1000, 0, 0, None)


@pytest.mark.parametrize("controller, message", [
    ("1", "needs controller: an object"),
    ("{}", "needs controller: an object"),
    ('{"mass_kg": [1, 2, 3]}', "'mass_kg' is not a \\[controller\\] key"),
    ('{"kp": [1, 2]}', "kp must be a list of three finite numbers"),
    ('{"kp": [1, 2, "x"]}', "kp must be a list of three finite numbers"),
    ('{"kp": [1, 2, true]}', "kp must be a list of three finite numbers"),
])
def test_a_malformed_set_parameter_is_refused_by_the_wire_format(controller, message):
    with pytest.raises(CommandError, match=message):
        parse(f'{{"cmd": "set-parameter", "controller": {controller}}}')


@pytest.mark.parametrize("changes, message", [
    ({"kp": (25.0, -1.0, 25.0)}, r"\[controller\] kp: must be > 0 on every axis, got -1.0 on y"),
    ({"delta": (0.3, 0.0125, 0.0125)}, r"\[controller\] bounds on x: lower \+ delta"),
    ({"lower_bounds": (0.1, -0.2, -0.35)}, r"need lower < 0 < upper"),
    ({"kp": (1.0, 1.0, 1.0), "xi": (1.0, 1.0, 1.0)}, "give kp and kd, or omega_n and xi, not both"),
])
def test_values_the_config_file_would_refuse_are_refused_with_its_line(changes, message):
    with pytest.raises(CommandError, match=message):
        tuned(PAPER, changes)


def test_gains_by_kp_keep_kd_and_by_omega_n_recompute_both():
    assert tuned(PAPER, {"kp": (30.0, 30.0, 30.0)}).controller.gains == ((30.0,) * 3, (8.5, 8.5, 8.5))
    by_omega = tuned(tuned(PAPER, {"kp": (30.0,) * 3}), {"omega_n": (4.0, 4.0, 4.0)}).controller
    assert by_omega.kp is None and by_omega.gains == ((16.0,) * 3, (6.8, 6.8, 6.8))


def test_new_bounds_and_condition_14_for_what_runs():
    narrower = tuned(CIRCLE, {"upper_bounds": (0.15, 0.25, 0.3)}).controller
    low, high = narrower.reference_interval
    assert low == pytest.approx((-0.1875, -0.1875, -0.3375)) and high == pytest.approx((0.1375, 0.2375, 0.2875))
    assert bounds_refusal("hold", (0, 0, 0), narrower) is None
    assert bounds_refusal("velocity", (0.1375, 0, 0), narrower) is None
    assert "moves at 0.2 on x, outside the new interval [-0.1875, 0.1375]" in \
        bounds_refusal("velocity", (0.2, 0, 0), narrower)
    assert "checked for the whole trajectory" in bounds_refusal("trajectory", (0, 0, 0), narrower)
    assert "checked for the whole approach" in bounds_refusal("approach", (0, 0, 0), narrower)
    # the server: the configured trajectory keeps (14) under new bounds, or they are refused
    command, config, references = Tuning(CIRCLE).command({"upper_bounds": (0.15, 0.25, 0.3)}, status())
    assert dict(zip(APPLIED, unpack(pack(command)).waypoints))["upper_bounds"] == (0.15, 0.25, 0.3)
    assert references.upper == pytest.approx((0.1375, 0.2375, 0.2875))
    with pytest.raises(CommandError, match="configured trajectory daisy would break it: .* on x"):
        Tuning(PAPER).command({"upper_bounds": (0.15, 0.25, 0.3)}, status())
    with pytest.raises(CommandError, match="moves at 0.2 on x"):
        Tuning(CIRCLE).command({"upper_bounds": (0.15, 0.25, 0.3)}, status("RUNNING", "velocity", (0.2, 0, 0)))
    gains_only, _, no_references = Tuning(PAPER).command({"lambda": (2.0, 2.0, 2.0)},
                                                         status("RUNNING", "trajectory", (0.2, 0, 0)))
    assert no_references is None  # gains and lambda: any time, (14) does not depend on them
    assert dict(zip(APPLIED, gains_only.waypoints))["lambda"] == (2.0, 2.0, 2.0)
    assert controller_values(PAPER.controller)["kd"] == [8.5, 8.5, 8.5]


OLD = ShapingLimits((-0.1875,) * 2 + (-0.3375,), (0.2375,) * 2 + (0.2875,), (0.5, 0.5, 1.0), (5.0, 5.0, 10.0))


@settings(max_examples=40, deadline=None)
@given(source=st.sampled_from(["velocity", "goal", "stop"]), ticks=st.integers(10, 1500),
       shrink=st.floats(0.3, 1.0), target=st.tuples(*[st.floats(-1.0, 1.0)] * 3))
def test_a_shaped_motion_keeps_the_new_interval_after_relimit(source, ticks, shrink, target):
    """Whatever the motion did before, once its velocity lies in the new interval at the change, every
    velocity after it does (condition (14) for the new bounds), and the reference stays continuous."""
    m = Motion(0.001, OLD, OLD)
    if source == "velocity":
        m.velocity(target, 5.0)
    else:
        m.goal(tuple(3 * v for v in target))
        if source == "stop":
            for k in range(1, 400):
                m.sample(k * 0.001)
            m.stop()
    t = m.t
    for k in range(1, ticks + 1):
        m.sample(t + k * 0.001)
    new = dataclasses.replace(OLD, lower=tuple(v * shrink for v in OLD.lower), upper=tuple(v * shrink for v in OLD.upper))
    if not new.contains(m.state.qdot):
        return  # the server and the loop refuse this change: the velocity is outside the new interval
    before = m.state
    m.relimit(new, new)
    t = m.t
    samples = [m.sample(t + k * 0.001) for k in range(1, 6001)]
    assert all(new.contains(s.qdot, 1e-9) for s in samples)
    assert max(abs(a - b) for a, b in zip(samples[0].qdot, before.qdot)) < 0.01  # no jump at the change


def test_the_command_server_hands_an_accepted_change_to_the_loop_and_follows_it():
    """In-process: set-parameter through Server.handle; the loop's end gets the six vectors; status
    reports the new values; a refusal sends nothing to the loop; not while arming."""
    import json
    import socket

    from omr_rt.commands.server import TO_LOOP, Server, _Client

    loop, server_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    loop.setblocking(False)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    a, b = socket.socketpair()
    try:
        srv = Server(listener, server_end, CIRCLE)
        srv.status = status()
        client = _Client(a, 1000.0)

        def handle(line: bytes) -> dict:
            return json.loads(srv.handle(client, line))

        def to_loop() -> list:
            out = []
            while True:
                try:
                    data = loop.recv(1 << 16)
                except BlockingIOError:
                    return out
                if data[:1] == TO_LOOP:
                    out.append(unpack(data[1:]))

        assert handle(b'{"cmd": "set-parameter", "controller": {"upper_bounds": [0.15, 0.25, 0.3]}}') == \
            {"ok": {"accepted": "set-parameter"}}
        (command,) = to_loop()
        assert dict(zip(APPLIED, command.waypoints))["upper_bounds"] == (0.15, 0.25, 0.3)
        answer = handle(b'{"cmd": "status"}')["ok"]
        assert answer["upper_bounds"] == [0.15, 0.25, 0.3] and answer["controller"]["upper_bounds"] == [0.15, 0.25, 0.3]
        assert "would break it" in handle(b'{"cmd": "set-parameter", "controller": {"upper_bounds": [0.05, 0.25, 0.3]}}')[
            "error"]
        srv.status = status("ARMING")
        assert handle(b'{"cmd": "set-parameter", "controller": {"kp": [9, 9, 9]}}')["error"] == \
            "set-parameter: not while ARMING"
        assert to_loop() == []
    finally:
        for s in (loop, server_end, listener, a, b):
            s.close()


def test_send_set_parameter_groups(cli):
    from omr_rt.cli.send import controller_values

    assert controller_values(["kp", "30", "30", "30", "lambda", "2", "2", "2"]) == {"kp": [30.0] * 3,
                                                                                   "lambda": [2.0] * 3}
    result = cli("send", "--socket", "/nonexistent/cmd.sock", "set-parameter", "kp", "30", "30")
    assert result.returncode == 2 and "set-parameter takes KEY X Y PHI groups" in result.stderr
