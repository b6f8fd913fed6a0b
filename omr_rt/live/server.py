"""The live server process: the loop's records, as the logger got them, served to Foxglove clients.

It runs :func:`live_main` in a process of its own (:mod:`omr_rt.live.process`
forks it), as a batch job at nice 10 on the CPUs the loop does not use, as
the logger does: it never competes with the loop, and the log never waits for it. The
logger copies each batch it receives to it (:class:`omr_rt.logs.tee.Tee`:
non-blocking, a batch it cannot take is dropped and counted in the log's
``omr_rt.live`` metadata). Here the batch is decimated (state and timing to
``[live] rate_hz``; frames only while someone subscribed to them) and written
by the log's own :func:`~omr_rt.logs.logger.write_records` into the live
channels (:mod:`omr_rt.live.channels`). The SDK's server queues at most
``client_backlog`` messages per client and drops the oldest past that, so a
client that does not read costs memory it bounds, not time. Its counters go
out on ``/omr/live`` once a second and to stderr at the end. It ends when
the logger closes its socket (the daemon's end, or the logger's).
"""

from __future__ import annotations

import pickle
import signal
import socket
import sys
import time

import foxglove
import orjson

from ..commands.server import socket_path
from ..logs.layout import FRAMES_RECEIVED, FRAMES_SENT, METADATA, RX_TOPIC, STATE, STATE_TOPIC, TIMING, TIMING_TOPIC, TX_TOPIC
from ..logs.logger import write_records
from ..realtime.setup import run_in_background
from .address import read_tls
from .channels import STATS_SCHEMA, STATS_TOPIC, LiveChannels, LiveSink, log_channel
from .commands import Commander, Listener, capabilities, services

LINGER_S = 0.5  # at the end, before the server stops
_TOPIC_OF = {STATE: STATE_TOPIC, TIMING: TIMING_TOPIC, FRAMES_RECEIVED: RX_TOPIC, FRAMES_SENT: TX_TOPIC}


def wanted_records(records, channels: LiveChannels) -> list:
    """The records of a batch that reach someone: state and timing when due (decimated by their wall
    time), frames while their channel has a subscriber, events and commands always."""
    out = []
    for rec in records:
        kind = rec[0]
        if kind == METADATA:
            continue
        topic = _TOPIC_OF.get(kind)
        if topic is None:
            out.append(rec)
        elif kind == STATE or kind == TIMING:
            if channels.due(topic, rec[1]):
                out.append(rec)
        elif channels.wanted(topic):
            out.append(rec)
    return out


def start_server(live, listener, services_, name: str, capabilities_, playback_time_range=None):
    """foxglove-sdk's WebSocket server with the [live] section's address, TLS and backlog."""
    cert, key = read_tls(live.tls_cert, live.tls_key)
    return foxglove.start_server(name=name, host=live.host, port=live.port, capabilities=capabilities_,
                                 server_listener=listener, supported_encodings=["json"], services=services_,
                                 message_backlog_size=live.client_backlog, tls_cert=cert, tls_key=key,
                                 playback_time_range=playback_time_range)


def live_main(sock: socket.socket, config, background_cpus) -> int:
    """Serve until the logger closes ``sock``; 0, or 1 if the server could not start."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    run_in_background(background_cpus)  # before the SDK's threads start: they inherit it
    foxglove.set_log_level("CRITICAL")  # the SDK's own lines (a client's garbage, say) are not the journal's
    live = config.live
    counts = dict.fromkeys(STATS_SCHEMA["properties"], 0)
    commander = Commander(socket_path(config.commands.socket))
    listener = Listener(commander, live.accept_commands, counts)
    c = config.controller
    channels = LiveChannels(live.rate_hz, live.path_length, lower=c.lower_bounds, upper=c.upper_bounds)
    stats = log_channel(STATS_TOPIC, STATS_SCHEMA)
    try:
        server = start_server(live, listener, services(commander, live.accept_commands), "omr-rt",
                              capabilities(live.accept_commands))
    except Exception as exc:  # the port is taken, a bad certificate: the daemon runs on without a live view
        print(f"omr-rt: live: cannot serve on {live.host}:{live.port}: {exc}", file=sys.stderr)
        sock.close()
        return 1
    listener.server = server
    sink = LiveSink(channels)
    sock.settimeout(1.0)
    next_stats = time.monotonic() + 1.0
    try:
        while True:
            try:
                data = sock.recv(1 << 20)
            except socket.timeout:
                data = None
            except OSError:
                break
            if data == b"":
                break
            if data:
                counts["batches"] += 1
                write_records(sink, wanted_records(pickle.loads(data), channels))
            now = time.monotonic()
            if now >= next_stats:
                next_stats = now + 1.0
                if stats.has_sinks():
                    stats.log(orjson.dumps(counts), log_time=time.time_ns())
                listener.publish_parameters()
    finally:
        time.sleep(LINGER_S)  # the SDK has no flush: what was just logged (the stop's events) goes out meanwhile
        server.stop()
        commander.close()
        sock.close()
        print("omr-rt: live: " + ", ".join(f"{k} {v}" for k, v in counts.items()), file=sys.stderr)
    return 0
