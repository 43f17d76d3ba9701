"""ISO 11783-3 BAM receive, vectors from the TP.CM / TP.DT layouts."""

import struct

from canav.bus.tp import BamAssembler


def _bam(size, pgn):
    # control 32 (BAM), size u16, packets = ceil(size/7), 0xFF, PGN 24 bits little-endian
    return struct.pack("<BHBB", 32, size, -(-size // 7), 0xFF) + pgn.to_bytes(3, "little")


def test_bam_reassembly():
    payload = bytes(range(20))       # 20 bytes -> 3 packets
    b = BamAssembler()
    assert b.feed(60416, 0x1C, 0xFF, _bam(20, 65242), 0.0) is None
    assert b.feed(60160, 0x1C, 0xFF, bytes([1]) + payload[0:7], 0.05) is None
    assert b.feed(60160, 0x1C, 0xFF, bytes([2]) + payload[7:14], 0.10) is None
    assert b.feed(60160, 0x1C, 0xFF, bytes([3]) + payload[14:20] + b"\xff", 0.15) == (65242, payload)
    assert len(b) == 0


def test_bam_timeout_abort_and_bad():
    b = BamAssembler()
    b.feed(60416, 1, 0xFF, _bam(20, 65242), 0.0)
    assert b.feed(60160, 1, 0xFF, bytes([1]) + bytes(7), 1.0) is None     # > T1 750 ms later
    assert b.stats.timed_out == 1 and len(b) == 0
    b.feed(60416, 1, 0xFF, _bam(20, 65242), 2.0)
    b.feed(60416, 1, 0xFF, _bam(30, 65242), 2.01)                         # new BAM aborts the old
    assert b.stats.aborted == 1
    assert b.feed(60416, 2, 0xFF, struct.pack("<BHBB", 32, 20, 9, 0xFF) + b"\0\0\0", 2.0) is None
    assert b.stats.bad_frames == 1                                         # packet count inconsistent
    assert b.feed(60160, 1, 0xFF, bytes([7]) + bytes(7), 2.02) is None     # sequence beyond count
    assert b.expire(10.0) == 1
