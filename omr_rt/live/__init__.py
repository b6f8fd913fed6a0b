"""The live view: the log's channels served over the Foxglove WebSocket protocol (foxglove-sdk).

``channels`` (the log's JSON channels and the 3D and Log panels' views),
``commands`` (teleop, parameters and services as a client of the command
socket), ``server`` (the live server process the daemon starts, fed by the
logger), ``playback`` (``omr-rt replay --live``), ``address`` (host, port,
TLS and the warning for a non-loopback host). foxglove-sdk is imported only
where a server runs, never in the loop's process.
"""
