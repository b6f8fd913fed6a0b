"""The daemon's telemetry watch on a real (python-can virtual) bus, with a bus member that counts
the requests the boards would receive."""

import can

from omr_rt import config as config_mod
from omr_rt.boards.watch import BoardWatch
from omr_rt.canbus import cansimple as cs
from omr_rt.daemon.hardware import OdriveAxes


def test_telemetry_is_asked_only_of_boards_that_have_been_heard():
    """While STARTING no board has answered: the poller asks none of them (at the defaults it would
    put about 200 RTR frames a second on a bus where nobody listens); once node 1 sends a heartbeat,
    only node 1 is asked, every telemetry message at [boards] telemetry_rate_hz."""
    config = config_mod.from_dict({})
    channel = "watch-test"
    host, board = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    try:
        hw = OdriveAxes.from_config(host, config)
        watch = BoardWatch(hw, config, event=lambda *a: None, status=lambda *a: None, stop=lambda *a: None,
                           armed=lambda: False)

        def requests_during(seconds: float, start: float) -> list[int]:
            for k in range(int(seconds * 1000)):
                watch.housekeeping(start + k * 0.001)
            frames = []
            while (msg := board.recv(0.0)) is not None:
                if msg.is_remote_frame:
                    frames.append(msg.arbitration_id)
            return frames

        assert requests_during(1.0, 0.0) == []  # nobody heard from: nothing asked
        frame_id, data = cs.encode(1, cs.Heartbeat(0, cs.AxisState.IDLE, 0, False))
        board.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        hw.read()
        asked = requests_during(1.0, 1.0)
        assert {ident >> 5 for ident in asked} == {1}
        # every telemetry message, each at its rate, for 1 s
        assert {ident & 0x1F for ident in asked} == {cls.CMD for cls in cs.TELEMETRY}
        for cls in cs.TELEMETRY:
            assert abs(asked.count(cs.arbitration_id(1, cls.CMD)) - config.boards.telemetry_rate_hz) <= 1, cls
    finally:
        host.shutdown()
        board.shutdown()
