"""NMEA 2000 fast packet: fragmentation and reassembly of messages up to 223 bytes.

Byte 0 of every frame: sequence counter (bits 5-7) and frame counter (bits 0-4).
Frame 0 carries the total length in byte 1 and the first 6 payload bytes; frames
1..n carry 7 bytes each; the last frame is padded with 0xFF.

Reassembly is keyed on (PGN, source address, sequence counter), so messages of
several sources and interleaved messages of one source (different counters) are
kept apart. Frames of a message may arrive out of order. A partial message is
dropped when it is older than `timeout`, or when more than `frame_gap` passed
since its last frame (a sender transmits the frames of one message back to back,
and the same key comes back only after eight more messages): this stops frames
of an old, incomplete message from being mixed into a new one with the same
counter. A new frame 0 for a key that already holds a frame 0 restarts it.
Memory is bounded: at most `max_partials` partial messages are kept (the oldest
is dropped), each of at most 32 frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_PAYLOAD = 6 + 31 * 7  # 223 bytes


def frame_count(length: int) -> int:
    """Number of frames for a payload of `length` bytes."""
    return 1 if length <= 6 else 1 + -(-(length - 6) // 7)


def fragment(pgn: int, payload: bytes, seq: int) -> list[bytes]:
    """Frames (8 data bytes each) of one fast-packet message with sequence counter `seq`.

    `pgn` is not encoded in the data; it is part of the signature so that callers
    keep one counter per PGN (see FastPacketSender).
    """
    n = len(payload)
    if not 0 < n <= MAX_PAYLOAD:
        raise ValueError(f"fast-packet payload of {n} bytes (PGN {pgn}); allowed 1..{MAX_PAYLOAD}")
    if not 0 <= seq <= 7:
        raise ValueError(f"sequence counter {seq} out of range 0..7")
    head = seq << 5
    frames = [bytes((head, n)) + payload[:6].ljust(6, b"\xff")]
    for i, pos in enumerate(range(6, n, 7), start=1):
        frames.append(bytes((head | i,)) + payload[pos:pos + 7].ljust(7, b"\xff"))
    return frames


class FastPacketSender:
    """One sequence counter per PGN, advanced for every message sent."""

    def __init__(self) -> None:
        self._seq: dict[int, int] = {}

    def next_seq(self, pgn: int) -> int:
        s = self._seq.get(pgn, 0)
        self._seq[pgn] = (s + 1) & 7
        return s

    def frames(self, pgn: int, payload: bytes) -> list[bytes]:
        return fragment(pgn, payload, self.next_seq(pgn))


@dataclass
class FastPacketStats:
    completed: int = 0
    timed_out: int = 0       # partial messages dropped by age or frame gap
    restarted: int = 0       # partial messages discarded by a new frame 0 or an inconsistent frame
    overflow: int = 0        # partial messages dropped to keep memory bounded
    bad_frames: int = 0      # frames with an impossible length or frame counter
    duplicates: int = 0


@dataclass
class _Partial:
    t_first: float
    t_last: float
    length: int = -1                         # known once frame 0 arrived
    chunks: dict[int, bytes] = field(default_factory=dict)


class FastPacketAssembler:
    def __init__(self, timeout: float = 0.75, frame_gap: float = 0.1, max_partials: int = 64) -> None:
        if timeout <= 0 or frame_gap <= 0 or max_partials < 1:
            raise ValueError("timeout and frame_gap must be > 0 and max_partials >= 1")
        self.timeout = timeout
        self.frame_gap = frame_gap
        self.max_partials = max_partials
        self._partials: dict[tuple[int, int, int], _Partial] = {}
        self.stats = FastPacketStats()

    def __len__(self) -> int:
        """Number of partial messages held."""
        return len(self._partials)

    def _stale(self, p: _Partial, t: float) -> bool:
        return t - p.t_first > self.timeout or t - p.t_last > self.frame_gap or t < p.t_first - self.frame_gap

    def feed(self, pgn: int, source: int, data: bytes | bytearray, t: float) -> bytes | None:
        """Add one frame; returns the payload when this frame completes a message.

        Returns None for frames that do not (yet) complete one; frames that cannot
        belong to any message (too short, length byte 0 or > 223) are counted in
        stats.bad_frames and return None.
        """
        if len(data) < 2:
            self.stats.bad_frames += 1
            return None
        b0 = data[0]
        seq, idx = b0 >> 5, b0 & 0x1F
        key = (pgn, source, seq)
        p = self._partials.get(key)
        if p is not None and self._stale(p, t):
            del self._partials[key]
            self.stats.timed_out += 1
            p = None
        if idx == 0:
            length = data[1]
            if not 0 < length <= MAX_PAYLOAD:
                self.stats.bad_frames += 1
                return None
            if p is not None and p.length >= 0:
                del self._partials[key]     # a new message with this counter
                self.stats.restarted += 1
                p = None
            n = frame_count(length)
            if p is not None and any(i >= n for i in p.chunks):
                del self._partials[key]     # early frames of another message
                self.stats.restarted += 1
                p = None
            chunk = bytes(data[2:8])
            if n == 1:
                if p is not None:
                    del self._partials[key]
                if len(chunk) < length:
                    self.stats.bad_frames += 1
                    return None
                self.stats.completed += 1
                return chunk[:length]
            if p is None:
                p = self._new(key, t)
            p.length = length
            p.chunks[0] = chunk
        else:
            if p is not None and p.length >= 0 and idx >= frame_count(p.length):
                del self._partials[key]
                self.stats.restarted += 1
                p = None
            chunk = bytes(data[1:8])
            if p is None:
                p = self._new(key, t)
            old = p.chunks.get(idx)
            if old is not None:
                if old == chunk:
                    self.stats.duplicates += 1
                    p.t_last = t
                    return None
                # same slot, other content: the old partial belonged to another message
                del self._partials[key]
                self.stats.restarted += 1
                p = self._new(key, t)
            p.chunks[idx] = chunk
        p.t_last = max(p.t_last, t)
        if p.length >= 0 and len(p.chunks) == frame_count(p.length):
            del self._partials[key]
            payload = b"".join(p.chunks[i] for i in range(len(p.chunks)))
            if len(payload) < p.length:     # a frame shorter than 8 bytes
                self.stats.bad_frames += 1
                return None
            self.stats.completed += 1
            return payload[:p.length]
        return None

    def _new(self, key: tuple[int, int, int], t: float) -> _Partial:
        if len(self._partials) >= self.max_partials:
            self.expire(t)
        while len(self._partials) >= self.max_partials:
            oldest = min(self._partials, key=lambda k: self._partials[k].t_first)
            del self._partials[oldest]
            self.stats.overflow += 1
        p = self._partials[key] = _Partial(t, t)
        return p

    def expire(self, now: float) -> int:
        """Drop partial messages that can no longer complete; returns how many."""
        if not self._partials:
            return 0
        dead = [k for k, p in self._partials.items() if self._stale(p, now)]
        for k in dead:
            del self._partials[k]
        self.stats.timed_out += len(dead)
        return len(dead)

    def clear(self) -> None:
        self._partials.clear()
