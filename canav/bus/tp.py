"""ISO 11783-3 / J1939-21 transport protocol, broadcast (BAM) receive.

TP.CM (PGN 60416) byte 0 = 32 (BAM): bytes 1-2 message size (9..1785), byte 3
number of packets, byte 4 0xFF, bytes 5-7 the PGN of the packeted message.
TP.DT (PGN 60160): byte 0 sequence number 1..n, bytes 1-7 data; the last packet
is padded with 0xFF. One BAM session per source address; a new BAM from the same
source aborts the running one. A session is dropped when no TP.DT arrived for
T1 = 750 ms (the standard's receive timeout).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from canav.bus.j1939 import PGN_TP_CM, PGN_TP_DT

TP_BAM = 32
TP_ABORT = 255
MAX_SIZE = 1785


@dataclass
class BamStats:
    completed: int = 0
    aborted: int = 0
    timed_out: int = 0
    bad_frames: int = 0


@dataclass
class _Session:
    pgn: int
    size: int
    packets: int
    t_last: float
    data: dict[int, bytes] = field(default_factory=dict)


class BamAssembler:
    """Reassembles broadcast TP sessions; `feed` returns (pgn, payload) when one completes."""

    def __init__(self, t1: float = 0.75) -> None:
        self.t1 = t1
        self._sessions: dict[int, _Session] = {}
        self.stats = BamStats()

    def __len__(self) -> int:
        return len(self._sessions)

    def feed(self, pgn: int, source: int, dest: int, data: bytes | bytearray, t: float) -> tuple[int, bytes] | None:
        if pgn == PGN_TP_CM:
            return self._cm(source, dest, data, t)
        if pgn == PGN_TP_DT:
            return self._dt(source, dest, data, t)
        return None

    def _cm(self, source: int, dest: int, data: bytes | bytearray, t: float) -> None:
        if len(data) < 8:
            self.stats.bad_frames += 1
            return None
        control = data[0]
        if control == TP_ABORT:
            if self._sessions.pop(source, None) is not None:
                self.stats.aborted += 1
            return None
        if control != TP_BAM or dest != 0xFF:
            return None        # connection-mode sessions are not accepted (no CTS is sent)
        size = data[1] | (data[2] << 8)
        packets = data[3]
        pgn = data[5] | (data[6] << 8) | (data[7] << 16)
        if not 9 <= size <= MAX_SIZE or packets != -(-size // 7):
            self.stats.bad_frames += 1
            return None
        if self._sessions.pop(source, None) is not None:
            self.stats.aborted += 1
        self._sessions[source] = _Session(pgn, size, packets, t)
        return None

    def _dt(self, source: int, dest: int, data: bytes | bytearray, t: float) -> tuple[int, bytes] | None:
        s = self._sessions.get(source)
        if s is None or dest != 0xFF:
            return None
        if t - s.t_last > self.t1:
            del self._sessions[source]
            self.stats.timed_out += 1
            return None
        if len(data) < 8 or not 1 <= data[0] <= s.packets:
            self.stats.bad_frames += 1
            return None
        s.data[data[0]] = bytes(data[1:8])
        s.t_last = t
        if len(s.data) == s.packets:
            del self._sessions[source]
            self.stats.completed += 1
            payload = b"".join(s.data[i] for i in range(1, s.packets + 1))[:s.size]
            return s.pgn, payload
        return None

    def expire(self, now: float) -> int:
        if not self._sessions:
            return 0
        dead = [sa for sa, s in self._sessions.items() if now - s.t_last > self.t1]
        for sa in dead:
            del self._sessions[sa]
        self.stats.timed_out += len(dead)
        return len(dead)
