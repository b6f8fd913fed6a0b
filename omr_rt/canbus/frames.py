"""Raw CAN frame records: the real-time path's alternative to ``can.Message``.

A record is a plain tuple ``(timestamp_s, arbitration_id, flags, dlc, data)``
with ``flags`` a bit set of :data:`FLAG_EXTENDED`, :data:`FLAG_RTR`,
:data:`FLAG_ERROR`, and for CAN FD frames :data:`FLAG_FD` with
:data:`FLAG_BRS` (bit rate switch) and :data:`FLAG_ESI` (error state
indicator); ``data`` is the payload (empty for a remote frame) and ``dlc`` its
length in bytes, as python-can's ``Message.dlc`` (0-8, or up to 64 for FD).
Building a ``can.Message`` costs a few microseconds (it validates every field);
a 1 kHz loop that handles six frames a tick cannot afford it, so buses that can
(``localcan``) offer ``recv_records``/``send_records`` and the hardware layer
uses them; every other bus goes through :func:`from_message`/:func:`to_message`.
The log's frame records use the same fields.
"""

from __future__ import annotations

import can
from can.util import dlc2len, len2dlc

FLAG_EXTENDED, FLAG_RTR, FLAG_ERROR, FLAG_FD, FLAG_BRS, FLAG_ESI = 1, 2, 4, 8, 16, 32


def flags_of(msg: can.Message) -> int:
    return (FLAG_EXTENDED if msg.is_extended_id else 0) | (FLAG_RTR if msg.is_remote_frame else 0) \
        | (FLAG_ERROR if msg.is_error_frame else 0) | (FLAG_FD if msg.is_fd else 0) \
        | (FLAG_BRS if msg.bitrate_switch else 0) | (FLAG_ESI if msg.error_state_indicator else 0)


def fd_length(length: int) -> int:
    """The data bytes [0-64] an FD frame of ``length`` bytes carries on the wire: the next
    length a DLC can say (0-8, 12, 16, 20, 24, 32, 48, 64), padded with zeros, as SocketCAN
    sends it."""
    return dlc2len(len2dlc(length))


def from_message(msg: can.Message) -> tuple:
    """can.Message -> record."""
    return (msg.timestamp, msg.arbitration_id, flags_of(msg), msg.dlc,
            b"" if msg.is_remote_frame else bytes(msg.data))


def to_message(record: tuple, channel=None, is_rx: bool = True) -> can.Message:
    """record -> can.Message."""
    timestamp, arbitration_id, flags, dlc, data = record
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=flags & FLAG_EXTENDED != 0,
                       is_remote_frame=flags & FLAG_RTR != 0, is_error_frame=flags & FLAG_ERROR != 0,
                       is_fd=flags & FLAG_FD != 0, bitrate_switch=flags & FLAG_BRS != 0,
                       error_state_indicator=flags & FLAG_ESI != 0, dlc=dlc, data=data, channel=channel,
                       is_rx=is_rx)


def accepts(filters, arbitration_id: int, flags: int) -> bool:
    """python-can's filter rule (``can_id``, ``can_mask``, optional ``extended``) on a record's
    fields; as in python-can, the FD flags play no part."""
    if not filters:
        return True
    extended = bool(flags & FLAG_EXTENDED)
    for f in filters:
        if "extended" in f and f["extended"] != extended:
            continue
        if (f["can_id"] ^ arbitration_id) & f["can_mask"] == 0:
            return True
    return False


_NOT_PLAIN = FLAG_RTR | FLAG_FD | FLAG_BRS | FLAG_ESI


def _wire_record(record: tuple) -> tuple:
    arbitration_id, flags, dlc, data = record
    if flags & FLAG_FD:
        if flags & FLAG_RTR:
            raise ValueError("CAN FD has no remote frames")
        if not 0 <= dlc <= 64 or len(data) > 64:
            raise ValueError("a CAN FD frame carries at most 64 data bytes")
        dlc = length = fd_length(dlc)
    else:
        if not 0 <= dlc <= 8 or len(data) > 8:
            raise ValueError("a classical CAN frame carries at most 8 data bytes")
        if flags & (FLAG_BRS | FLAG_ESI):
            raise ValueError("bitrate_switch and error_state_indicator are CAN FD flags")
        length = 0 if flags & FLAG_RTR else dlc
    return (arbitration_id, flags, dlc, bytes(data[:length]).ljust(length, b"\0"))


def on_the_wire(records):
    """``(arbitration_id, flags, dlc, data)`` records as a wire carries them: ``data`` cut or
    padded with zeros to ``dlc`` bytes (none for a remote frame), an FD frame's to
    :func:`fd_length` (its ``dlc`` too). ValueError for the first record no wire can carry.
    Plain classical frames (the real-time loop's) pass as they are, with no copy."""
    out = records
    for k, (_, flags, dlc, data) in enumerate(records):
        if flags & _NOT_PLAIN or dlc != len(data) or dlc > 8:
            if out is records:
                out = list(records)
            out[k] = _wire_record(records[k])
    return out
