"""ISO 11783-5 (J1939-81) address claim for canav's own node, as a state machine.

No asyncio and no clock of its own: the caller passes `now` and sends whatever
list of frames a call returns. Procedure:

* start(now): request for Address Claimed (PGN 59904 -> 60928, to global, from
  the null address 254). State REQUESTING: the claims the other nodes send in
  reply are collected for a pseudo-random delay of 0-153 ms (0.6 ms times an
  8-bit number drawn from the NAME, as ISO 11783-5 and J1939-81 define it:
  different nodes that start together do not claim at the same instant).
* The tick (or received frame) that reaches the delay sends our claim (PGN
  60928, NAME) from the preferred address, or, when a reply showed it held by a
  lower NAME, from the next free address of the pool. State CLAIMING;
  `can_send` becomes True only after `claim_wait` (250 ms, or longer when the
  caller asks) without a contending claim (the contention window before any
  other traffic; ISO 11783-5 asks for at least 250 ms).
* A request for 60928 (global or to our address) is answered with our claim, or,
  when we have no address, with "cannot claim" (from 254) after a pseudo-random
  delay of 0-153 ms (returned by the tick that reaches it).
* A claim of our address by another NAME: the numerically lower NAME keeps it.
  We win: claim again. We lose: an arbitrary-address-capable node claims the
  next free address of `address_pool` (and waits `claim_wait` again); otherwise it
  sends "cannot claim" and stays silent (state CANNOT_CLAIM, can_send False).
* Any other frame that uses our source address is a conflict: claim again
  (at most once per `reclaim_interval`).
* Destination-specific requests to us for PGNs not in `answered_pgns` get a NACK
  (PGN 59392, control byte 1), as J1939-21 asks.
The NAME layout is the DBC's AddressClaimed message (make_name / parse_name).
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import Enum

import can

from canav.bus import j1939 as J
from canav.bus.dbc import default_index

CLAIM_WAIT = 0.250          # s: ISO 11783-5's contention window after a claim before other traffic
                            # (the shortest `claim_wait`)
_M64 = (1 << 64) - 1
DELAY_STEP = 0.6e-3         # s: pseudo-random delays are 0..255 steps of 0.6 ms (0-153 ms)
_NAME_FIELDS = ("IdentityNumber", "ManufacturerCode", "EcuInstance", "FunctionInstance", "Function",
                "DeviceClass", "DeviceClassInstance", "IndustryGroup", "ArbitraryAddressCapable")


def make_name(identity: int, manufacturer: int, function: int, *, ecu_instance: int = 0,
              function_instance: int = 0, device_class: int = 0, device_class_instance: int = 0,
              industry_group: int = 2, arbitrary_capable: bool = True) -> int:
    """64-bit ISO 11783-5 NAME from its fields (industry group 2 = agriculture)."""
    vals = dict(zip(_NAME_FIELDS, (identity, manufacturer, ecu_instance, function_instance, function,
                                   device_class, device_class_instance, industry_group,
                                   int(arbitrary_capable))))
    codec = default_index().codec(J.PGN_ADDRESS_CLAIMED)
    for s in codec.signals:
        if not 0 <= vals[s.name] <= s.raw_max:
            raise ValueError(f"NAME field {s.name}={vals[s.name]} out of range 0..{s.raw_max}")
    data = bytearray(codec.encode_native([vals[n] for n in codec.names]))
    data[6] &= 0xFE            # bit 48 reserved: 0 in a NAME
    return int.from_bytes(data, "little")


def parse_name(name: int) -> dict[str, int]:
    codec = default_index().codec(J.PGN_ADDRESS_CLAIMED)
    return codec.decode(name.to_bytes(8, "little"))


def is_arbitrary_capable(name: int) -> bool:
    return bool(name >> 63)


class ClaimState(Enum):
    IDLE = "idle"                  # start() not called yet
    REQUESTING = "requesting"      # request sent, collecting replies for the random delay
    CLAIMING = "claiming"          # claim sent, waiting claim_wait (>= 250 ms) for contention
    CLAIMED = "claimed"            # address held; may send
    CANNOT_CLAIM = "cannot_claim"  # no address; silent except for "cannot claim"


class AddressClaimer:
    def __init__(self, name: int, preferred: int, arbitrary_capable: bool | None = None,
                 address_pool: Iterable[int] = range(128, 248), reclaim_interval: float = 1.0,
                 answered_pgns: Iterable[int] = (), claim_wait: float = CLAIM_WAIT) -> None:
        if not 0 <= name < 1 << 64:
            raise ValueError("NAME must be a 64-bit unsigned integer")
        if not 0 <= preferred <= 253:
            raise ValueError(f"preferred address {preferred} out of range 0..253")
        if not claim_wait >= CLAIM_WAIT:
            raise ValueError(f"claim_wait {claim_wait} s shorter than ISO 11783-5's {CLAIM_WAIT} s")
        self.name = name
        self.preferred = preferred
        self.arbitrary_capable = is_arbitrary_capable(name) if arbitrary_capable is None else arbitrary_capable
        self.address_pool = tuple(a for a in address_pool if 0 <= a <= 253)
        self.reclaim_interval = reclaim_interval
        self.answered_pgns = set(answered_pgns) | {J.PGN_ADDRESS_CLAIMED}
        self.claim_wait = float(claim_wait)
        self.state = ClaimState.IDLE
        self._address = preferred
        self._deadline = 0.0
        self._last_reclaim = -1e18
        self.others: dict[int, int] = {}   # address -> NAME of other nodes that claimed it
        self.conflicts = 0
        self.lost = 0
        self._cannot_due: float | None = None
        self._claim_due: float | None = None
        self._claim_delay: float | None = None
        self._rand = name           # state of the NAME-seeded generator (_random_delay)

    # ------------------------------------------------------------------ state
    @property
    def address(self) -> int:
        """Our source address; 254 (null) without one."""
        return self._address if self.state in (ClaimState.CLAIMING, ClaimState.CLAIMED) else J.NULL_ADDRESS

    @property
    def can_send(self) -> bool:
        return self.state is ClaimState.CLAIMED

    # ------------------------------------------------------------------ frames
    def _claim(self, sa: int, now: float) -> can.Message:
        return can.Message(timestamp=now, arbitration_id=J.make_id(J.PGN_ADDRESS_CLAIMED, sa, 6, J.GLOBAL_ADDRESS),
                           data=self.name.to_bytes(8, "little"), is_extended_id=True, is_rx=False,
                           check=False)

    def _request(self, now: float) -> can.Message:
        return can.Message(timestamp=now, arbitration_id=J.make_id(J.PGN_REQUEST, J.NULL_ADDRESS, 6, J.GLOBAL_ADDRESS),
                           data=J.PGN_ADDRESS_CLAIMED.to_bytes(3, "little"), is_extended_id=True, is_rx=False,
                           check=False)

    def _nack(self, pgn: int, dest: int, now: float) -> can.Message:
        data = bytes((1, 0xFF, 0xFF, 0xFF, dest)) + pgn.to_bytes(3, "little")
        return can.Message(timestamp=now, arbitration_id=J.make_id(J.PGN_ACK, self._address, 6, J.GLOBAL_ADDRESS),
                           data=data, is_extended_id=True, is_rx=False, check=False)

    def _begin_claim(self, sa: int, now: float) -> list[can.Message]:
        self._address = sa
        self.state = ClaimState.CLAIMING
        self._deadline = now + self.claim_wait
        return [self._claim(sa, now)]

    def _cannot_claim(self, now: float) -> list[can.Message]:
        self.state = ClaimState.CANNOT_CLAIM
        return [self._claim(J.NULL_ADDRESS, now)]

    def _next_free(self) -> int | None:
        pool = self.address_pool
        if not pool:
            return None
        start = pool.index(self._address) + 1 if self._address in pool else 0
        for k in range(len(pool)):
            a = pool[(start + k) % len(pool)]
            other = self.others.get(a)
            if a != self._address and (other is None or other > self.name):
                return a
        return None

    # ------------------------------------------------------------------ API
    def start(self, now: float) -> list[can.Message]:
        """Request the others' claims; our claim follows after the random delay (tick)."""
        self.state = ClaimState.REQUESTING
        self._claim_delay = self._random_delay()
        self._claim_due = now + self._claim_delay
        return [self._request(now)] + self.tick(now)

    def _first_claim(self, now: float) -> list[can.Message]:
        """Claim the preferred address, or the next free one when a reply to our
        request showed it held by a lower NAME."""
        other = self.others.get(self.preferred)
        self._address = self.preferred
        if other is not None and other < self.name:
            a = self._next_free() if self.arbitrary_capable else None
            if a is None:
                return self._cannot_claim(now)
            return self._begin_claim(a, now)
        return self._begin_claim(self.preferred, now)

    def _random_delay(self) -> float:
        """0..153 ms: 0.6 ms times an 8-bit number (ISO 11783-5 / J1939-81), the top byte of
        the next output of SplitMix64 seeded with the NAME: deterministic per node, and
        NAMEs that differ in one bit give unrelated delays."""
        self._rand = z = (self._rand + 0x9E3779B97F4A7C15) & _M64
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        return ((z ^ (z >> 31)) >> 56) * DELAY_STEP

    @property
    def claim_delay(self) -> float | None:
        """The delay between our request and our first claim (None before start)."""
        return self._claim_delay

    def tick(self, now: float) -> list[can.Message]:
        if self.state is ClaimState.CLAIMED and self._cannot_due is None:
            return []           # claimed, no timer running: every frame but a few
        out: list[can.Message] = []
        if self.state is ClaimState.REQUESTING and self._claim_due is not None and now >= self._claim_due:
            self._claim_due = None
            out += self._first_claim(now)
        if self.state is ClaimState.CLAIMING and now >= self._deadline:
            self.state = ClaimState.CLAIMED
        if self._cannot_due is not None and now >= self._cannot_due:
            self._cannot_due = None
            if self.state is ClaimState.CANNOT_CLAIM:
                out.append(self._claim(J.NULL_ADDRESS, now))
        return out

    def on_frame(self, msg: can.Message, now: float) -> list[can.Message]:
        """Feed every received frame; returns the frames to send in reply."""
        if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return []
        aid = msg.arbitration_id
        sa = aid & 0xFF
        # J.pgn_of / J.destination_of inlined (this runs for every received frame)
        if ((aid >> 16) & 0xFF) >= J.PDU2_MIN_PF:
            pgn, dest = (aid >> 8) & 0x3FFFF, J.GLOBAL_ADDRESS
        else:
            pgn, dest = (aid >> 8) & 0x3FF00, (aid >> 8) & 0xFF
        if pgn == J.PGN_ADDRESS_CLAIMED and len(msg.data) >= 8:
            return self._on_claim(int.from_bytes(msg.data[:8], "little"), sa, now)
        if pgn == J.PGN_REQUEST and len(msg.data) >= 3:
            return self._on_request(int.from_bytes(msg.data[:3], "little"), sa, dest, now)
        if self.state in (ClaimState.CLAIMING, ClaimState.CLAIMED) and sa == self._address:
            # someone else is using our address without claiming it
            self.conflicts += 1
            if now - self._last_reclaim >= self.reclaim_interval:
                self._last_reclaim = now
                return [self._claim(self._address, now)]
        return []

    def _on_request(self, requested: int, sa: int, dest: int, now: float) -> list[can.Message]:
        to_us = dest == J.GLOBAL_ADDRESS or (self.state is not ClaimState.CANNOT_CLAIM and dest == self._address)
        if not to_us:
            return []
        if requested == J.PGN_ADDRESS_CLAIMED:
            if self.state in (ClaimState.IDLE, ClaimState.REQUESTING):
                return []                 # no address yet: our claim follows the delay
            if self.state is ClaimState.CANNOT_CLAIM:
                if self._cannot_due is None:
                    self._cannot_due = now + self._random_delay()
                return self.tick(now)
            return [self._claim(self._address, now)]
        if (dest != J.GLOBAL_ADDRESS and requested not in self.answered_pgns
                and self.state is ClaimState.CLAIMED):
            return [self._nack(requested, sa, now)]
        return []

    def _on_claim(self, other: int, sa: int, now: float) -> list[can.Message]:
        if other == self.name:
            return []                     # our own claim echoed back
        if sa == J.NULL_ADDRESS:
            return []                     # someone else's "cannot claim"
        self.others = {a: n for a, n in self.others.items() if n != other}
        self.others[sa] = other
        if self.state not in (ClaimState.CLAIMING, ClaimState.CLAIMED) or sa != self._address:
            return []
        if self.name < other:
            return [self._claim(self._address, now)]      # we keep the address
        self.lost += 1
        a = self._next_free() if self.arbitrary_capable else None
        if a is None:
            return self._cannot_claim(now)
        return self._begin_claim(a, now)
