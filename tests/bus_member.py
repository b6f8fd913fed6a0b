"""A member of any python-can bus in its own process, for tests/test_back2back.py.

    python bus_member.py INTERFACE CHANNEL OPTIONS_JSON N

Joins the bus (``can.Bus(interface=INTERFACE, channel=CHANNEL, **OPTIONS)``),
prints "joined", sends each of the next N frames it receives back unchanged,
then prints them as one JSON line: one list of the fields
(:func:`fields`) and the timestamp per frame.
"""

import json
import sys

import can


def fields(msg: can.Message) -> list:
    return [msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_fd, msg.bitrate_switch,
            msg.error_state_indicator, msg.dlc, bytes(msg.data).hex()]


def main() -> int:
    interface, channel, options, count = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), int(sys.argv[4])
    with can.Bus(interface=interface, channel=channel, **options) as bus:
        print("joined", flush=True)
        seen = []
        while len(seen) < count:
            msg = bus.recv(60.0)  # a guest under emulation is slow
            if msg is None:
                break
            seen.append(fields(msg) + [msg.timestamp])
            bus.send(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                                 is_remote_frame=msg.is_remote_frame, is_fd=msg.is_fd,
                                 bitrate_switch=msg.bitrate_switch,
                                 error_state_indicator=msg.error_state_indicator, dlc=msg.dlc, data=msg.data))
    print(json.dumps(seen), flush=True)
    return 0 if len(seen) == count else 1


if __name__ == "__main__":
    sys.exit(main())
