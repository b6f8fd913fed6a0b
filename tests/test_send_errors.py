"""Transient CAN send errors, injected by firmware-sim on localcan (a full TX queue, a bus nobody
acks): short ones ride through, retried and counted; a long one stops the robot, and the stop's
frames still reach the boards once the bus is back."""

import pytest

from busrecorder import stopped_safely
from test_exit_paths import run_path

RIDE_THROUGH = [
    ("send-error:at=2.0,for=0.001", 1),  # about one tick's sends, every retry with them
    ("send-error:at=2.0,for=0.005", 3),  # a 5 ms burst
    ("send-error:rate=0.02,at=1.0,seed=4", 10),  # sporadic: mostly made good by the retry in the tick
]


@pytest.mark.parametrize("spec, at_least", RIDE_THROUGH, ids=["one", "5ms", "sporadic"])
def test_transient_send_errors_ride_through(tmp_path, channel, spec, at_least):
    code, summary, err, frames, log = run_path(tmp_path, channel, extra="at_end = \"stop\"\nduration_s = 4.0\n",
                                               sim_faults=[spec])
    assert code == 0, (summary and summary["exit_reason"], err)
    assert summary["exit_reason"] == "stopped: reference finished"
    assert summary["frames"]["send_errors"] >= at_least
    assert stopped_safely(frames)


def test_sends_failing_for_50_ms_stop_the_robot_safely(tmp_path, channel):
    code, summary, err, frames, log = run_path(tmp_path, channel, args=("--duration", 10),
                                               sim_faults=["send-error:at=2.0,for=0.05"])
    assert code == 3, err
    assert summary["exit_reason"].startswith("fault: CAN sends failing for") and summary["state"] == "FAULT"
    assert summary["stop"]["kind"] == "immediate" and summary["stop"]["unsent"] == []
    # the zero torques and the IDLE requests went out once the bus was back, within safe_stop_retry_s
    assert stopped_safely(frames)
    assert summary["frames"]["send_errors"] > 20 * 3  # 20 ms of ticks, each tried three times
