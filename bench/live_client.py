"""``python -m bench.live_client PORT SECONDS``: a Foxglove client subscribed to every channel of the
live server, reading all it is sent for SECONDS; prints the messages per topic as JSON."""

import json
import struct
import sys
import time

from websockets.sync.client import connect


def main(port: int, seconds: float) -> int:
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], proxy=None, max_size=None,
                         open_timeout=2, close_timeout=1, legacy=True)
            break
        except (OSError, TimeoutError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    topics, counts, subscribed = {}, {}, False
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                frame = None
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    topics.update({c["id"]: c["topic"] for c in message["channels"]})
            elif isinstance(frame, bytes) and frame[0] == 1:
                topic = topics.get(struct.unpack_from("<I", frame, 1)[0], "?")
                counts[topic] = counts.get(topic, 0) + 1
            if not subscribed and len(topics) >= 13:  # the log's 6 channels, 7 views and /omr/live
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": channel_id, "channelId": channel_id} for channel_id in topics]}))
                topics = {channel_id: topic for channel_id, topic in topics.items()}  # subscription id = channel id
                subscribed = True
    except Exception:  # the server went away with the daemon
        pass
    finally:
        ws.close()
    print(json.dumps(counts))
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]), float(sys.argv[2])))
