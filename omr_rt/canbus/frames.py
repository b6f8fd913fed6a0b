"""Raw CAN frame records: the real-time path's alternative to ``can.Message``.

A record is a plain tuple ``(timestamp_s, arbitration_id, flags, dlc, data)``
with ``flags`` a bit set of :data:`FLAG_EXTENDED`, :data:`FLAG_RTR` and
:data:`FLAG_ERROR`, and ``data`` the payload bytes (empty for a remote frame).
Building a ``can.Message`` costs a few microseconds (it validates every field);
a 1 kHz loop that handles six frames a tick cannot afford it, so buses that can
(``localcan``) offer ``recv_records``/``send_records`` and the hardware layer
uses them; every other bus goes through :func:`from_message`/:func:`to_message`.
The log's frame records use the same fields.
"""

from __future__ import annotations

import can

FLAG_EXTENDED, FLAG_RTR, FLAG_ERROR = 1, 2, 4


def flags_of(msg: can.Message) -> int:
    return (FLAG_EXTENDED if msg.is_extended_id else 0) | (FLAG_RTR if msg.is_remote_frame else 0) \
        | (FLAG_ERROR if msg.is_error_frame else 0)


def from_message(msg: can.Message) -> tuple:
    """can.Message -> record."""
    return (msg.timestamp, msg.arbitration_id, flags_of(msg), msg.dlc,
            b"" if msg.is_remote_frame else bytes(msg.data))


def to_message(record: tuple, channel=None, is_rx: bool = True) -> can.Message:
    """record -> can.Message."""
    timestamp, arbitration_id, flags, dlc, data = record
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=bool(flags & FLAG_EXTENDED),
                       is_remote_frame=bool(flags & FLAG_RTR), is_error_frame=bool(flags & FLAG_ERROR),
                       dlc=dlc, data=data, channel=channel, is_rx=is_rx)


def accepts(filters, arbitration_id: int, flags: int) -> bool:
    """python-can's filter rule (``can_id``, ``can_mask``, optional ``extended``) on a record's fields."""
    if not filters:
        return True
    extended = bool(flags & FLAG_EXTENDED)
    for f in filters:
        if "extended" in f and f["extended"] != extended:
            continue
        if (f["can_id"] ^ arbitration_id) & f["can_mask"] == 0:
            return True
    return False
