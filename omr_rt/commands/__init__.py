"""Commands: the wire format people and programs speak, and the server process that takes them.

``protocol`` parses and checks a command (one JSON object) and packs it for the
loop; ``server`` is the process that owns the Unix socket, answers clients,
rate-limits them and hands the loop what it accepted; the loop only unpacks
(``omr_rt.daemon.commandlink``). ``omr_rt.client`` is the Python client.
"""
