"""ISO 11783-3 / SAE J1939-21 transport protocol, receive side: broadcast (BAM) and
connection mode (RTS/CTS).

TP.CM (PGN 60416) byte 0 is the control byte, bytes 5-7 the PGN of the packeted
message (little-endian) in every form:

* 16 RTS  (originator -> us): bytes 1-2 message size (9..1785), byte 3 number of
  packets, byte 4 the most packets the originator sends per CTS (0xFF: no limit).
* 17 CTS  (us -> originator): byte 1 packets that may be sent, byte 2 the next
  packet number, bytes 3-4 0xFF.
* 19 EoMA (us -> originator): bytes 1-2 size, byte 3 packets, byte 4 0xFF.
* 32 BAM  (originator -> global): bytes 1-2 size, byte 3 packets, byte 4 0xFF.
* 255 Abort (either way): byte 1 the reason (ABORT_*), bytes 2-4 0xFF.

TP.DT (PGN 60160): byte 0 the sequence number 1..n, bytes 1-7 data; the last
packet is padded with 0xFF.

Connection mode, as the responder: an RTS to our address opens a session
(one per originator; a new RTS from it replaces the running one). We answer with
a CTS for min(RTS byte 4, `window`, packets left) packets from the next one; when
they are in, the next CTS; when all are in, the EoMA and the message is returned.
A DT out of order aborts (reason 7 bad sequence, 8 duplicate); an Abort from the
originator ends the session. Timeouts, from the standard: T1 = 750 ms after a DT
without the next one, T2 = 1250 ms after our CTS without a DT: the session is
aborted (reason 3 timeout, sent to the originator). T3 (1250 ms, the originator
waiting for our CTS/EoMA) and T4 (1050 ms, the originator waiting after a
CTS(0) "hold") are the originator's timers: we send neither late (the CTS goes
out with the frame that completes a window, inside Tr = 200 ms) nor holds.
More than `max_sessions` sessions at once: the new RTS is refused with
reason 1 (already in sessions, cannot support another).

The frames to send (CTS, EoMA, Abort) are queued as (destination, data) pairs;
the owner takes them with `take_replies()` and sends them from its own address
with PGN 60416 (TP.CM is PDU1: the destination is the originator).

Broadcast: one BAM session per source; a new BAM from the same source replaces
the running one; a session is dropped when no DT came for T1 = 750 ms.

Without an own address (`own_address=None`, a passive listener such as
`canav decode`), connection-mode sessions between other nodes are reassembled
too, from the RTS and the DTs, without replies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from canav.bus.j1939 import GLOBAL_ADDRESS, PGN_TP_CM, PGN_TP_DT

TP_RTS = 16
TP_CTS = 17
TP_EOMA = 19
TP_BAM = 32
TP_ABORT = 255
MAX_SIZE = 1785

# Connection Abort reasons (J1939-21 / ISO 11783-3)
ABORT_BUSY = 1            # already in one or more sessions, cannot support another
ABORT_RESOURCES = 2       # system resources were needed for another task
ABORT_TIMEOUT = 3         # a timeout occurred
ABORT_CTS_IN_TRANSFER = 4
ABORT_RETRANSMIT = 5
ABORT_UNEXPECTED_DT = 6
ABORT_BAD_SEQUENCE = 7
ABORT_DUPLICATE = 8
ABORT_OTHER = 250        # a reason not in the list (here: an inconsistent RTS)

T1 = 0.750    # s: a receiver waiting for the next DT
T2 = 1.250    # s: a receiver waiting for a DT after its CTS
T3 = 1.250    # s: the originator waiting for a CTS / EoMA after its last DT (not ours)
T4 = 1.050    # s: the originator waiting after a CTS(0) hold (not ours)


@dataclass
class TpStats:
    completed: int = 0        # messages reassembled (BAM and connection mode)
    aborted: int = 0          # sessions ended by the originator (Abort) or replaced by a new BAM/RTS
    timed_out: int = 0        # sessions dropped by T1 / T2
    bad_frames: int = 0       # TP frames that cannot belong to a session
    aborts_sent: int = 0      # Connection Abort frames we queued (timeouts, bad sequence, busy)
    refused: int = 0          # RTS refused (too many sessions)


BamStats = TpStats            # the former name


@dataclass
class _Session:
    pgn: int
    size: int
    packets: int
    t_last: float
    data: dict[int, bytes] = field(default_factory=dict)
    # connection mode (responder) only
    per_cts: int = 255        # RTS byte 4
    next: int = 1             # next sequence number expected
    window_end: int = 0       # last sequence number of the current CTS window
    waiting_dt_after_cts: bool = False

    def payload(self) -> bytes:
        return b"".join(self.data[i] for i in range(1, self.packets + 1))[:self.size]


def _cm(control: int, b1: int, b2: int, b3: int, b4: int, pgn: int) -> bytes:
    return bytes((control, b1, b2, b3, b4)) + pgn.to_bytes(3, "little")


class TransportReceiver:
    """Reassembles BAM and RTS/CTS sessions; `feed` returns (pgn, payload) when one completes.

    own_address  our address: RTS/DT to it are answered (CTS, EoMA, Abort, see
                 take_replies); None: passive, connection-mode sessions between any
                 nodes are followed without replies
    window       most packets we allow per CTS
    """

    def __init__(self, own_address: int | None = None, t1: float = T1, t2: float = T2, window: int = 16,
                 max_sessions: int = 16) -> None:
        if not 1 <= window <= 255:
            raise ValueError(f"window {window} out of range 1..255")
        self.own_address = own_address
        self.t1 = t1
        self.t2 = t2
        self.window = window
        self.max_sessions = max_sessions
        self._bam: dict[int, _Session] = {}                   # source -> session
        self._cm: dict[tuple[int, int], _Session] = {}        # (source, destination) -> session
        self._replies: list[tuple[int, bytes]] = []
        self.stats = TpStats()

    def __len__(self) -> int:
        return len(self._bam) + len(self._cm)

    # ------------------------------------------------------------------ API
    def feed(self, pgn: int, source: int, dest: int, data: bytes | bytearray, t: float) -> tuple[int, bytes] | None:
        if pgn == PGN_TP_CM:
            return self._on_cm(source, dest, data, t)
        if pgn == PGN_TP_DT:
            return self._on_dt(source, dest, data, t)
        return None

    def take_replies(self) -> list[tuple[int, bytes]]:
        """(destination, TP.CM data) of the frames to send, oldest first; clears the queue."""
        out, self._replies = self._replies, []
        return out

    def expire(self, now: float) -> int:
        """Drop sessions past T1/T2 (connection mode: an Abort, reason 3, is queued)."""
        if not self._bam and not self._cm:
            return 0            # no session open: most calls
        n = 0
        for sa in [sa for sa, s in self._bam.items() if now - s.t_last > self.t1]:
            del self._bam[sa]
            n += 1
        for key in [k for k, s in self._cm.items() if self._late(s, now)]:
            self._timeout(key, self._cm[key])
            n += 1
        self.stats.timed_out += n
        return n

    # ------------------------------------------------------------------ helpers
    def _responder(self, dest: int) -> bool:
        return self.own_address is not None and dest == self.own_address

    def _late(self, s: _Session, now: float) -> bool:
        return now - s.t_last > (self.t2 if s.waiting_dt_after_cts else self.t1)

    def _abort(self, to: int, reason: int, pgn: int) -> None:
        self._replies.append((to, _cm(TP_ABORT, reason, 0xFF, 0xFF, 0xFF, pgn)))
        self.stats.aborts_sent += 1

    def _timeout(self, key: tuple[int, int], s: _Session) -> None:
        del self._cm[key]
        if self._responder(key[1]):
            self._abort(key[0], ABORT_TIMEOUT, s.pgn)

    def _cts(self, source: int, s: _Session, t: float) -> None:
        n = min(s.per_cts, self.window, s.packets - s.next + 1)
        s.window_end = s.next + n - 1
        s.waiting_dt_after_cts = True
        s.t_last = t
        self._replies.append((source, _cm(TP_CTS, n, s.next, 0xFF, 0xFF, s.pgn)))

    @staticmethod
    def _announce(data: bytes | bytearray) -> tuple[int, int, int] | None:
        """(size, packets, pgn) of an RTS/BAM, None when inconsistent."""
        size = data[1] | (data[2] << 8)
        packets = data[3]
        pgn = data[5] | (data[6] << 8) | (data[7] << 16)
        if not 9 <= size <= MAX_SIZE or packets != -(-size // 7):
            return None
        return size, packets, pgn

    # ------------------------------------------------------------------ TP.CM
    def _on_cm(self, source: int, dest: int, data: bytes | bytearray, t: float) -> None:
        if len(data) < 8:
            self.stats.bad_frames += 1
            return None
        control = data[0]
        if control == TP_BAM:
            if dest != GLOBAL_ADDRESS:
                self.stats.bad_frames += 1
                return None
            ann = self._announce(data)
            if ann is None:
                self.stats.bad_frames += 1
                return None
            if self._bam.pop(source, None) is not None:
                self.stats.aborted += 1
            self._bam[source] = _Session(ann[2], ann[0], ann[1], t)
            return None
        if control == TP_ABORT:
            if dest == GLOBAL_ADDRESS:
                return None
            # an Abort from the originator (to the responder) or from the responder (passive)
            for key in ((source, dest), (dest, source)):
                if self._cm.pop(key, None) is not None:
                    self.stats.aborted += 1
            return None
        if control == TP_RTS:
            if dest == GLOBAL_ADDRESS:
                self.stats.bad_frames += 1
                return None
            if not (self._responder(dest) or self.own_address is None):
                return None                      # a session between two other nodes
            ann = self._announce(data)
            pgn = data[5] | (data[6] << 8) | (data[7] << 16)
            if ann is None:
                self.stats.bad_frames += 1
                if self._responder(dest):
                    self._abort(source, ABORT_OTHER, pgn)
                return None
            key = (source, dest)
            if self._cm.pop(key, None) is not None:
                self.stats.aborted += 1          # the originator restarted
            elif len(self._cm) >= self.max_sessions:
                self.stats.refused += 1
                if self._responder(dest):
                    self._abort(source, ABORT_BUSY, pgn)
                return None
            s = self._cm[key] = _Session(ann[2], ann[0], ann[1], t, per_cts=data[4] or 255)
            if self._responder(dest):
                self._cts(source, s, t)
            else:
                s.waiting_dt_after_cts = True    # passive: the responder's CTS comes between (T2)
            return None
        # CTS / EoMA: the responder's frames; nothing for us to do (we send no RTS)
        return None

    # ------------------------------------------------------------------ TP.DT
    def _on_dt(self, source: int, dest: int, data: bytes | bytearray, t: float) -> tuple[int, bytes] | None:
        if dest == GLOBAL_ADDRESS:
            return self._bam_dt(source, data, t)
        key = (source, dest)
        s = self._cm.get(key)
        if s is None:
            return None                          # not a session of ours (or already closed)
        if self._late(s, t):
            self.stats.timed_out += 1
            self._timeout(key, s)
            return None
        if len(data) < 8 or not 1 <= data[0] <= s.packets:
            self.stats.bad_frames += 1
            return None
        seq = data[0]
        if not self._responder(dest):            # passive: any order, like BAM
            s.data[seq] = bytes(data[1:8])
            s.t_last = t
            if len(s.data) == s.packets:
                del self._cm[key]
                self.stats.completed += 1
                return s.pgn, s.payload()
            return None
        if seq != s.next or seq > s.window_end:
            del self._cm[key]
            self._abort(source, ABORT_DUPLICATE if seq < s.next else ABORT_BAD_SEQUENCE, s.pgn)
            return None
        s.data[seq] = bytes(data[1:8])
        s.next += 1
        s.t_last = t
        s.waiting_dt_after_cts = False
        if seq == s.packets:
            del self._cm[key]
            self.stats.completed += 1
            self._replies.append((source, _cm(TP_EOMA, s.size & 0xFF, s.size >> 8, s.packets, 0xFF, s.pgn)))
            return s.pgn, s.payload()
        if seq == s.window_end:
            self._cts(source, s, t)
        return None

    def _bam_dt(self, source: int, data: bytes | bytearray, t: float) -> tuple[int, bytes] | None:
        s = self._bam.get(source)
        if s is None:
            return None
        if t - s.t_last > self.t1:
            del self._bam[source]
            self.stats.timed_out += 1
            return None
        if len(data) < 8 or not 1 <= data[0] <= s.packets:
            self.stats.bad_frames += 1
            return None
        s.data[data[0]] = bytes(data[1:8])
        s.t_last = t
        if len(s.data) == s.packets:
            del self._bam[source]
            self.stats.completed += 1
            return s.pgn, s.payload()
        return None


class BamAssembler(TransportReceiver):
    """A passive receiver (no own address): BAM, and RTS/CTS sessions between other
    nodes followed from their frames (canav decode)."""

    def __init__(self, t1: float = T1) -> None:
        super().__init__(own_address=None, t1=t1)
