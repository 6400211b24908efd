"""MAVLink 2 frames for the messages of every tick, without pymavlink's per-message objects.

pymavlink builds a message object per packet and parses byte by byte: tens of microseconds a
packet in Python, on the critical path of every tick (the IMU sample in, the setpoint out).
:func:`pack` writes a frame from the wire-order fields of a message class exactly as pymavlink's
``pack`` does (MAVLink 2, unsigned, trailing zeros of the payload stripped, CRC with the
message's ``crc_extra``: byte for byte the same, tested), and :func:`split` checks a datagram's
frames (start byte, length, no signature, known message, CRC) and returns them, or None for
anything it does not vouch for (the codec then hands the whole datagram to pymavlink's parser).
"""

from __future__ import annotations

import os
import struct
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # as morphquad.link.messages: MAVLink 2
from pymavlink.dialects.v20 import common as _mav

STX_V2 = 0xFD
_HEADER = struct.Struct("<BBBBBBBHB")  # stx, len, incompat, compat, seq, system, component, id low 16, id high 8
_CRC = struct.Struct("<H")
_EXTRA = {mid: bytes([cls.crc_extra]) for mid, cls in _mav.mavlink_map.items()}


def _crc(body: bytes, msg_id: int) -> int:
    return _mav.x25crc(body + _EXTRA[msg_id]).crc


def pack(mav: Any, cls: Any, *fields) -> bytes:
    """The frame of message class ``cls`` with ``fields`` in its wire order, from ``mav``'s
    system, component and sequence number (what ``cls(...).pack(mav)`` returns)."""
    payload = cls.unpacker.pack(*fields)
    n = len(payload)
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    mid = cls.id
    head = _HEADER.pack(STX_V2, n, 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, mid & 0xFFFF, mid >> 16)
    body = head[1:] + payload[:n]
    return head[:1] + body + _CRC.pack(_crc(body, mid))


def split(data: bytes) -> list[tuple[int, bytes]] | None:
    """``(message id, frame)`` per frame of ``data``; None when any part is not a whole, unsigned,
    known MAVLink 2 frame with a good CRC."""
    out = []
    i, n = 0, len(data)
    while i < n:
        if n - i < 12 or data[i] != STX_V2 or data[i + 2] != 0:
            return None
        end = i + 12 + data[i + 1]
        mid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        if end > n or mid not in _EXTRA or _crc(data[i + 1 : end - 2], mid) != _CRC.unpack_from(data, end - 2)[0]:
            return None
        out.append((mid, data[i:end]))
        i = end
    return out


def fields(cls: Any, frame: bytes) -> tuple:
    """The wire-order fields of a frame of ``cls`` (its stripped zeros put back)."""
    payload = frame[10:-2]
    size = cls.unpacker.size
    if len(payload) < size:
        payload = payload + bytes(size - len(payload))
    return cls.unpacker.unpack(payload[:size])
