"""Commands over the real socket move the simulated robot inside the bounds, and refusals change nothing.

Lockstep where only the numbers matter (the deadman's time is simulated time there), real time for
the deadman itself. The bounds are the paper's: x, y in [-0.2, 0.25] m/s, phi in [-0.35, 0.3] rad/s.
"""

import json
import socket
import time

import pytest

from omr_rt.commands.protocol import CommandError
from omr_rt.logs.reader import McapLog

from commandrig import CommandedRun

LOWER, UPPER = (-0.2, -0.2, -0.35), (0.25, 0.25, 0.3)


def states(log):
    return [m for _, _, m in McapLog(log).messages(topics=["/omr/state"])]


def violation(ms):
    return max(max(v - hi, lo - v, 0.0) for m in ms for v, lo, hi in zip(m["qdot"], LOWER, UPPER))


def test_a_velocity_of_5_m_s_for_3_s_is_followed_at_the_bound(tmp_path, channel):
    with CommandedRun(tmp_path, channel, "[commands]\ntimeout_s = 3.0\n", lockstep=True) as run:
        answer = run.client.velocity(5.0, 5.0, 0.0, frame="world")
        assert answer == {"accepted": "velocity"}
        run.wait_for(lambda s: s["state"] == "HOLD" and s["t"] > 4.0, 60.0)  # the deadman ended it
        code, summary, err, _ = run.stop()
        assert code == 0, err
        assert summary["log_dropped_batches"] == 0  # lockstep waits for the logger: every tick is in the log
        ms = states(run.log)
        moving = [m for m in ms if max(abs(v) for v in m["qdot_d"]) > 1e-6]
        assert max(m["qdot_d"][0] for m in moving) == pytest.approx(0.2375)  # upper - delta, never beyond
        assert max(m["qdot_d"][1] for m in moving) == pytest.approx(0.2375)
        assert violation(ms) < 0.03 * 0.25  # the measured velocity: within the run's usual overshoot (3 %)
        cruising = [m for m in moving if m["qdot_d"][0] == pytest.approx(0.2375)]
        assert 2.0 < len(cruising) / 1000 < 3.0  # 3 s less the acceleration


def test_a_goal_1_m_away_is_reached_and_held_within_1_cm(tmp_path, channel):
    with CommandedRun(tmp_path, channel, lockstep=True) as run:
        run.client.goal(1.0, 0.0, 0.0)
        status = run.wait_for(lambda s: s["state"] == "HOLD" and s["source"] == "hold" and s["t"] > 2.0, 60.0)
        start = status["t"]
        run.wait_for(lambda s: s["t"] > start + 2.0, 60.0)  # held for 2 s more
        code, summary, err, sim = run.stop()
        assert code == 0, err
        held = [m for m in states(run.log) if start <= m["t"] <= start + 2.0]
        assert held and all(abs(m["q"][0] - 1.0) < 0.01 and abs(m["q"][1]) < 0.01 for m in held)
        assert abs(sim["pose"][0] - 1.0) < 0.01  # the plant, too
        assert violation(states(run.log)) < 0.03 * 0.25


def test_silence_after_a_velocity_command_stops_the_robot(tmp_path, channel):
    """Real time: the deadman (0.5 s) and then the stop's deceleration (0.2 m/s at 0.5 m/s^2 with the
    jerk ramp: 0.5 s)."""
    with CommandedRun(tmp_path, channel) as run:
        run.client.velocity(0.2, 0.0, 0.0, frame="world")
        sent = time.monotonic()
        run.wait_for(lambda s: s["source"] == "velocity", 2.0)  # the loop took it (status comes at 20 Hz)
        status = run.wait_for(lambda s: s["state"] == "HOLD" and s["source"] == "hold", 10.0)
        stopped = time.monotonic()
        assert 0.5 < stopped - sent < 0.5 + 0.5 + 0.3  # 0.3 s for the status's 20 Hz and a loaded machine
        assert max(abs(v) for v in status["velocity"]) < 0.02
        code, summary, err, _ = run.stop()
        assert code == 0, err


def test_a_refused_command_leaves_the_motion_unchanged(tmp_path, channel):
    bad = [b'{"cmd": "velocity", "vx": Infinity}', b'{"cmd": "goal", "x": 1e9, "y": 0, "phi": 0}', b"{not json",
           b'{"cmd": "fly"}', b'{"cmd": "arm"}', b'{"cmd": "clear-fault"}', b'{"cmd": "hold", "bogus": 1}']
    with CommandedRun(tmp_path, channel, lockstep=True) as run:
        run.client.goal(0.5, 0.2, 0.3)
        before = run.wait_for(lambda s: s["source"] == "goal", 5.0)
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as raw:
            raw.connect(str(run.socket))
            reader = raw.makefile("rb")
            answers = []
            for line in bad:
                raw.sendall(line + b"\n")
                answers.append(json.loads(reader.readline()))
        assert all(set(a) == {"error"} for a in answers), answers
        after = run.client.status()
        assert after["target"] == before["target"] == pytest.approx([0.5, 0.2, 0.3])
        status = run.wait_for(lambda s: s["source"] == "hold" and s["t"] > before["t"] + 1.0, 60.0)
        assert status["pose"] == pytest.approx([0.5, 0.2, 0.3], abs=0.01)
        code, summary, err, _ = run.stop()
    assert code == 0, err
    logged = [m for _, _, m in McapLog(run.log).messages(topics=["/omr/commands"])]
    assert sum('"error"' in m["answer"] for m in logged) == len(bad)  # every refusal logged with its answer
    assert all(m["source"].startswith(("test (pid", "client (pid")) for m in logged)
