"""Helpers shared by the CAN-layer tests."""

from __future__ import annotations

import can


def frame(can_id: int, data: bytes, t: float = 0.0) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=can_id, data=data, is_extended_id=True, check=False)


def fast_packet_frames(payload: bytes, seq: int) -> list[bytes]:
    """The standard's fragmentation, written out independently of canav.bus.fastpacket:
    frame 0 = [seq<<5 | 0, length, 6 bytes]; frame i = [seq<<5 | i, 7 bytes]; pad 0xFF."""
    out = [bytes([seq << 5, len(payload)]) + payload[:6]]
    rest = payload[6:]
    i = 1
    while rest:
        out.append(bytes([(seq << 5) | i]) + rest[:7])
        rest = rest[7:]
        i += 1
    out[-1] = out[-1] + b"\xff" * (8 - len(out[-1]))
    return out
