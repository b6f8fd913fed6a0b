"""A Foxglove WebSocket protocol client for tests: the ``websockets`` package and the protocol's spec.

Not the server's code: it speaks the protocol as Foxglove's app does (the
``foxglove.sdk.v1`` subprotocol, which foxglove-sdk 0.30 requires; JSON text
frames for control, the binary opcodes of the spec for data): server info,
advertisements, subscriptions, client publish, parameters, service calls,
playback control. :meth:`FoxgloveClient.pump` reads what has come, in order.
"""

from __future__ import annotations

import base64
import json
import struct
import time

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME, SERVICE_RESPONSE, PLAYBACK_STATE = 1, 2, 3, 5  # server -> client binary opcodes
CLIENT_MESSAGE_DATA, CLIENT_SERVICE_CALL, CLIENT_PLAYBACK_CONTROL = 1, 2, 3  # client -> server


class FoxgloveClient:
    def __init__(self, url: str, timeout_s: float = 20.0, max_queue: int | None = 1024, ssl=None):
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.ws = connect(url, subprotocols=[SUBPROTOCOL], max_queue=max_queue, max_size=None, proxy=None, ssl=ssl,
                                  open_timeout=2, close_timeout=1, legacy=True)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}  # id -> the advertised channel
        self.services: dict[str, dict] = {}
        self.statuses: list[dict] = []
        self.parameter_values: list[dict] = []
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time [ns], payload)
        self.service_responses: dict[int, bytes] = {}
        self.service_failures: dict[int, str] = {}
        self.playback_states: list[bytes] = []
        self.closed = False
        self._next = 1

    # -- reading ------------------------------------------------------------------------------

    def pump(self, seconds: float) -> None:
        """Read for ``seconds`` (or until the server closes)."""
        end = time.monotonic() + seconds
        while not self.closed:
            left = end - time.monotonic()
            if left <= 0:
                return
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            except Exception:  # ConnectionClosed: the server went away
                self.closed = True
                return
            self._handle(frame)

    def pump_until(self, condition, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not condition() and not self.closed and time.monotonic() < end:
            self.pump(0.05)
        return condition()

    def _handle(self, frame) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            op = message["op"]
            if op == "serverInfo":
                self.server_info = message
            elif op == "advertise":
                self.channels.update({c["id"]: c for c in message["channels"]})
            elif op == "unadvertise":
                for channel_id in message["channelIds"]:
                    self.channels.pop(channel_id, None)
            elif op == "advertiseServices":
                self.services.update({s["name"]: s for s in message["services"]})
            elif op == "status":
                self.statuses.append(message)
            elif op == "parameterValues":
                self.parameter_values.append(message)
            elif op == "serviceCallFailure":
                self.service_failures[message["callId"]] = message["message"]
            return
        opcode = frame[0]
        if opcode == MESSAGE_DATA:
            subscription, log_time = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((self.subscriptions.get(subscription, "?"), log_time, frame[13:]))
        elif opcode == SERVICE_RESPONSE:
            _, call, size = struct.unpack_from("<III", frame, 1)
            self.service_responses[call] = frame[13 + size:]
        elif opcode == PLAYBACK_STATE:
            self.playback_states.append(frame)

    # -- what came ------------------------------------------------------------------------------

    def channel(self, topic: str) -> dict:
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def received(self, topic: str) -> list[tuple[int, bytes]]:
        return [(t, data) for name, t, data in self.messages if name == topic]

    def decoded(self, topic: str) -> list[tuple[int, dict]]:
        return [(t, json.loads(data)) for t, data in self.received(topic)]

    # -- sending --------------------------------------------------------------------------------

    def _id(self) -> int:
        self._next += 1
        return self._next

    def send_json(self, message: dict) -> None:
        self.ws.send(json.dumps(message))

    def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sid = self._id()
            self.subscriptions[sid] = topic
            subs.append({"id": sid, "channelId": self.channel(topic)["id"]})
        self.send_json({"op": "subscribe", "subscriptions": subs})

    def advertise(self, topic: str, schema_name: str, encoding: str = "json") -> int:
        channel_id = self._id()
        self.send_json({"op": "advertise", "channels": [{"id": channel_id, "topic": topic, "encoding": encoding,
                                                         "schemaName": schema_name}]})
        return channel_id

    def publish(self, channel_id: int, message: dict | bytes) -> None:
        payload = message if isinstance(message, bytes) else json.dumps(message).encode()
        self.ws.send(struct.pack("<BI", CLIENT_MESSAGE_DATA, channel_id) + payload)

    def call_service(self, name: str, request: dict | None = None, timeout_s: float = 5.0) -> tuple[dict | None, str | None]:
        """(the JSON answer, None) or (None, the failure's message)."""
        call = self._id()
        payload = json.dumps(request or {}).encode()
        self.ws.send(struct.pack("<BIII", CLIENT_SERVICE_CALL, self.services[name]["id"], call, 4) + b"json" + payload)
        self.pump_until(lambda: call in self.service_responses or call in self.service_failures, timeout_s)
        if call in self.service_responses:
            return json.loads(self.service_responses[call]), None
        return None, self.service_failures.get(call, "no answer")

    def get_parameters(self, names=(), timeout_s: float = 5.0) -> dict[str, list]:
        request = f"get-{self._id()}"
        self.send_json({"op": "getParameters", "parameterNames": list(names), "id": request})
        self.pump_until(lambda: any(p.get("id") == request for p in self.parameter_values), timeout_s)
        answer = next(p for p in self.parameter_values if p.get("id") == request)
        return {p["name"]: p["value"] for p in answer["parameters"]}

    def set_parameters(self, values: dict[str, list], timeout_s: float = 5.0) -> dict[str, list]:
        request = f"set-{self._id()}"
        self.send_json({"op": "setParameters", "id": request, "parameters": [
            {"name": name, "value": value, "type": "float64_array"} for name, value in values.items()]})
        self.pump_until(lambda: any(p.get("id") == request for p in self.parameter_values), timeout_s)
        answer = next(p for p in self.parameter_values if p.get("id") == request)
        return {p["name"]: p["value"] for p in answer["parameters"]}

    def playback(self, play: bool, speed: float = 1.0, seek_ns: int | None = None, request_id: str = "r") -> None:
        """A playback control request (binary opcode 3: command u8, speed f32, had_seek u8, seek u64,
        request id length u32, request id)."""
        rid = request_id.encode()
        self.ws.send(struct.pack("<BBfBQI", CLIENT_PLAYBACK_CONTROL, 0 if play else 1, speed, seek_ns is not None,
                                 seek_ns or 0, len(rid)) + rid)

    def close(self) -> None:
        self.ws.close()

    def __enter__(self) -> "FoxgloveClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def schema_bytes(channel: dict) -> bytes:
    """An advertised channel's schema: base64 for binary encodings (protobuf), text otherwise."""
    if channel.get("schemaEncoding") == "protobuf":
        return base64.b64decode(channel["schema"])
    return channel["schema"].encode()


def protobuf_decoder(channel: dict):
    """A decoder for a protobuf channel built from its advertised FileDescriptorSet alone (Google's
    protobuf runtime; nothing of the server's)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(schema_bytes(channel))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return cls.FromString
