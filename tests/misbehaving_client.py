"""Foxglove clients that misbehave, as processes of their own (a test kills what does not end):

    python tests/misbehaving_client.py stalled PORT            subscribe to every channel, never read again
    python tests/misbehaving_client.py garbage PORT SECONDS    random binary frames, bad JSON, bogus
                                                               subscriptions and advertisements

``garbage`` prints {"sent": N, "disconnected": bool} at the end: the server may throw it out (the
SDK disconnects a client whose control queue fills with its answers), which ends it early.
"""

import json
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from foxglove_client import FoxgloveClient  # noqa: E402

MIN_CHANNELS = 13  # the log's 6, the 7 views


def stalled(port: int) -> int:
    client = FoxgloveClient(f"ws://127.0.0.1:{port}", max_queue=1)  # the library stops reading when 1 is queued
    client.pump_until(lambda: len(client.channels) >= MIN_CHANNELS, 20.0)
    client.subscribe([c["topic"] for c in client.channels.values()])
    print("subscribed", flush=True)
    time.sleep(3600)  # until killed
    return 0


def garbage(port: int, seconds: float) -> int:
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    rng = random.Random(5)
    end = time.monotonic() + seconds
    sent, disconnected = 0, False
    try:
        while time.monotonic() < end and not client.closed:
            client.ws.send(rng.randbytes(rng.randint(1, 2000)))
            client.ws.send("{not json" + "x" * rng.randint(0, 2000))
            client.send_json({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99999}]})
            client.send_json({"op": "advertise", "channels": [{"id": 7, "topic": "/evil", "encoding": "json",
                                                               "schemaName": "x"}]})
            client.publish(7, rng.randbytes(100))
            sent += 5
            client.pump(0.01)
    except Exception:  # ConnectionClosed: thrown out
        disconnected = True
    print(json.dumps({"sent": sent, "statuses": len(client.statuses), "disconnected": disconnected or client.closed}))
    client.close()
    return 0


if __name__ == "__main__":
    kind, port = sys.argv[1], int(sys.argv[2])
    sys.exit(stalled(port) if kind == "stalled" else garbage(port, float(sys.argv[3])))
