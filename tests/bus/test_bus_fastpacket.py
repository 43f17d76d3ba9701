"""NMEA 2000 fast packet: fragmentation vectors and property tests of reassembly."""

from __future__ import annotations

from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus_helpers import fast_packet_frames
from canav.bus.fastpacket import MAX_PAYLOAD, FastPacketAssembler, FastPacketSender, fragment, frame_count


def test_fragment_vector():
    payload = bytes(range(1, 16))           # 15 bytes: 6 in frame 0, 7 in frame 1, 2 + 5 pad in frame 2
    assert fragment(129029, payload, 5) == [
        bytes([0xA0, 15, 1, 2, 3, 4, 5, 6]),         # seq 5 << 5 = 0xA0, frame 0, length 15
        bytes([0xA1, 7, 8, 9, 10, 11, 12, 13]),
        bytes([0xA2, 14, 15, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]),
    ]
    assert fragment(1, payload, 5) == fast_packet_frames(payload, 5)
    assert [frame_count(n) for n in (1, 6, 7, 13, 14, 43, 223)] == [1, 1, 2, 2, 3, 7, 32]
    for bad in (b"", bytes(224)):
        with pytest.raises(ValueError):
            fragment(1, bad, 0)
    with pytest.raises(ValueError):
        fragment(1, b"x", 8)


def test_sender_counter_per_pgn():
    s = FastPacketSender()
    assert [s.next_seq(129029) for _ in range(9)] == [0, 1, 2, 3, 4, 5, 6, 7, 0]
    assert s.next_seq(129540) == 0


def test_reassembly_simple_and_restart():
    a = FastPacketAssembler()
    p = bytes(range(43))
    f = fragment(129029, p, 3)
    assert [a.feed(129029, 0x1C, x, 0.001 * i) for i, x in enumerate(f)] == [None] * 6 + [p]
    assert len(a) == 0 and a.stats.completed == 1
    # a new frame 0 with the same counter discards the partial message
    q = bytes(range(100, 143))
    g = fragment(129029, q, 3)
    a.feed(129029, 0x1C, f[0], 1.0)
    a.feed(129029, 0x1C, f[1], 1.001)
    out = [a.feed(129029, 0x1C, x, 1.002 + 0.001 * i) for i, x in enumerate(g)]
    assert out[-1] == q and out[:-1] == [None] * 6 and a.stats.restarted == 1


def test_out_of_order_within_a_message():
    a = FastPacketAssembler()
    p = bytes(range(50))
    f = fragment(1, p, 0)
    order = [3, 0, 1, 7, 2, 4, 6, 5]
    out = [a.feed(1, 9, f[i], 0.001 * k) for k, i in enumerate(order)]
    assert out[-1] == p and out.count(None) == len(f) - 1


def test_timeout_and_frame_gap():
    a = FastPacketAssembler(timeout=0.75, frame_gap=0.1)
    f = fragment(1, bytes(30), 0)
    a.feed(1, 9, f[0], 0.0)
    a.feed(1, 9, f[1], 0.05)
    assert len(a) == 1
    assert a.expire(0.1) == 0 and a.expire(0.2) == 1 and len(a) == 0
    # a late frame of the expired message does not complete anything
    assert a.feed(1, 9, f[2], 0.2) is None
    assert a.feed(1, 9, f[3], 0.21) is None


def test_bad_frames_counted():
    a = FastPacketAssembler()
    assert a.feed(1, 9, b"\x00", 0.0) is None                   # too short
    assert a.feed(1, 9, bytes([0x00, 0]), 0.0) is None          # length 0
    assert a.feed(1, 9, bytes([0x00, 224, 1, 2, 3, 4, 5, 6]), 0.0) is None
    assert a.stats.bad_frames == 3 and len(a) == 0


def test_memory_bounded_under_flood():
    a = FastPacketAssembler(max_partials=16)
    for i in range(2000):
        a.feed(i % 37, i % 251, bytes([(i % 8) << 5, 200, 0, 0, 0, 0, 0, 0]), i * 1e-4)
        assert len(a) <= 16
    assert a.stats.overflow + a.stats.restarted + a.stats.timed_out > 0


@st.composite
def _traffic(draw):
    """Messages of several sources and PGNs, as a sender would emit them (one counter
    per PGN and source, messages >= 0.2 s apart, frames 1 ms apart), then merged,
    with dropped frames and local reordering."""
    streams = draw(st.lists(st.tuples(st.sampled_from([129029, 129540, 130577]), st.integers(0, 253)),
                            min_size=1, max_size=4, unique=True))
    msgs = []          # (pgn, sa, payload)
    frames = []        # (t, pgn, sa, data, message index)
    for pgn, sa in streams:
        seq = draw(st.integers(0, 7))
        t = draw(st.floats(0.0, 0.3))
        for _ in range(draw(st.integers(1, 12))):
            n = draw(st.integers(1, 80) | st.integers(1, MAX_PAYLOAD))
            payload = draw(st.binary(min_size=n, max_size=n))
            k = len(msgs)
            msgs.append((pgn, sa, payload))
            for i, d in enumerate(fast_packet_frames(payload, seq)):
                frames.append((t + 0.001 * i, pgn, sa, d, k))
            seq = (seq + 1) & 7
            t += draw(st.floats(0.2, 0.6))
    frames.sort(key=lambda f: f[0])
    drop = draw(st.sets(st.integers(0, len(frames) - 1), max_size=max(1, len(frames) // 4)))
    kept = [f for i, f in enumerate(frames) if i not in drop]
    for pos in draw(st.lists(st.integers(0, max(0, len(kept) - 2)), max_size=len(kept))):
        if pos + 1 < len(kept):
            kept[pos], kept[pos + 1] = kept[pos + 1], kept[pos]
    lost = {frames[i][4] for i in drop}
    return msgs, kept, lost


@settings(max_examples=150, deadline=None)
@given(_traffic())
def test_every_complete_message_exactly_once(traffic):
    msgs, arrivals, lost = traffic
    a = FastPacketAssembler(max_partials=32)
    out = Counter()
    for t, pgn, sa, d, _ in arrivals:
        p = a.feed(pgn, sa, d, t)
        if p is not None:
            out[(pgn, sa, p)] += 1
        assert len(a) <= 32
    complete = Counter((m[0], m[1], m[2]) for k, m in enumerate(msgs) if k not in lost)
    assert out == complete            # each complete message once, unchanged; nothing incomplete
    a.expire(arrivals[-1][0] + 10.0 if arrivals else 10.0)
    assert len(a) == 0
