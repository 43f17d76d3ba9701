"""ISO 11783-5 address claim, each branch frame by frame."""

from __future__ import annotations

import can
import pytest

from canav.bus.address_claim import AddressClaimer, ClaimState, make_name, parse_name

NAME = make_name(1234, 999, 130, industry_group=2, arbitrary_capable=True)
FIXED = make_name(1234, 999, 130, industry_group=2, arbitrary_capable=False)


def claim(sa: int, name: int) -> can.Message:
    # PGN 60928 to global: 0x18EEFF00 | SA, data = NAME little-endian
    return can.Message(arbitration_id=0x18EEFF00 | sa, data=name.to_bytes(8, "little"), is_extended_id=True)


def request(sa: int, dest: int = 0xFF, pgn: int = 60928) -> can.Message:
    # PGN 59904 (0xEA00) PDU1: PS = destination; data = requested PGN, 3 bytes little-endian
    return can.Message(arbitration_id=0x18EA0000 | (dest << 8) | sa, data=pgn.to_bytes(3, "little"),
                       is_extended_id=True)


def test_name_layout_by_hand():
    # identity 1234 (bits 0-20), manufacturer 999 (21-31), function 130 (40-47), industry group 2 (60-62),
    # arbitrary-address-capable (63)
    expect = 1234 | (999 << 21) | (130 << 40) | (2 << 60) | (1 << 63)
    assert NAME == expect
    assert parse_name(NAME)["ManufacturerCode"] == 999
    with pytest.raises(ValueError):
        make_name(1 << 21, 1, 1)


def delay_of(name: int) -> float:
    """The claim delay written out from its definition: 0.6 ms times the top byte of the first
    output of SplitMix64 (Steele, Lea, Flood 2014) seeded with the NAME."""
    m = (1 << 64) - 1
    z = (name + 0x9E3779B97F4A7C15) & m
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    return ((z ^ (z >> 31)) >> 56) * 0.6e-3


def claimed(c: AddressClaimer, t0: float = 0.0) -> float:
    """start, then the tick that sends the claim; returns the claim's time."""
    c.start(t0)
    t = t0 + delay_of(c.name)
    [cl] = c.tick(t)
    assert cl.arbitration_id >> 8 & 0x3FFFF == 0xEEFF
    return t


def test_start_sends_request_then_claims_after_the_name_delay_then_waits_250ms():
    c = AddressClaimer(NAME, 0x1C)
    d = delay_of(NAME)
    assert 0.0 < d <= 0.153 and c.claim_delay is None
    [req] = c.start(0.0)                                      # the request alone
    assert req.arbitration_id == 0x18EAFFFE and bytes(req.data) == b"\x00\xee\x00"   # from null address 254
    assert c.state is ClaimState.REQUESTING and c.address == 0xFE and not c.can_send
    assert c.claim_delay == pytest.approx(d, abs=1e-12)
    assert c.tick(d - 1e-4) == []                             # not before the delay
    [cl] = c.tick(d)
    assert cl.arbitration_id == 0x18EEFF1C and bytes(cl.data) == NAME.to_bytes(8, "little")
    assert c.state is ClaimState.CLAIMING and not c.can_send and c.address == 0x1C
    c.tick(d + 0.249)
    assert not c.can_send                                     # 250 ms contention window after the claim
    c.tick(d + 0.250)
    assert c.can_send and c.address == 0x1C



def test_a_longer_claim_wait_holds_traffic_back_longer_never_shorter():
    c = AddressClaimer(NAME, 0x1C, claim_wait=0.28)
    t = claimed(c)
    c.tick(t + 0.279)
    assert not c.can_send                                     # still in the longer window
    c.tick(t + 0.280)
    assert c.can_send
    assert AddressClaimer(NAME, 0x1C).claim_wait == 0.25      # ISO 11783-5's 250 ms by default
    with pytest.raises(ValueError, match="claim_wait"):
        AddressClaimer(NAME, 0x1C, claim_wait=0.249)          # at least 250 ms

def test_claim_delay_comes_from_the_name():
    delays = {delay_of(make_name(i, 999, 130)) for i in range(200)}
    assert len(delays) > 100                                 # NAMEs differ -> delays differ
    for i in range(200):
        name = make_name(i, 999, 130)
        c = AddressClaimer(name, 0x1C)
        c.start(5.0)
        assert c.claim_delay == pytest.approx(delay_of(name), abs=1e-12)
        k = c.claim_delay / 0.6e-3
        assert abs(k - round(k)) < 1e-9 and 0 <= round(k) <= 255   # 0.6 ms steps, 0-153 ms
        assert AddressClaimer(name, 0x1C).start(0.0) and AddressClaimer(name, 0x1C)._random_delay() == \
            pytest.approx(c.claim_delay)                          # deterministic per node


def test_replies_during_the_delay_choose_the_address():
    # a node with a lower NAME answers our request from our preferred address: we claim the next free one
    c = AddressClaimer(NAME, 0x1C, address_pool=range(128, 131))
    c.start(0.0)
    assert c.on_frame(claim(0x1C, NAME - 1), 0.01) == []      # nothing to say yet: no claim sent
    assert c.on_frame(request(0x80), 0.02) == []              # no address yet: no reply to a request
    [cl] = c.tick(delay_of(NAME))
    assert cl.arbitration_id == 0x18EEFF00 | 128 and c.lost == 0
    # a higher NAME at our preferred address does not move us: we claim it (and win)
    c = AddressClaimer(NAME, 0x1C)
    c.start(0.0)
    c.on_frame(claim(0x1C, NAME + 1), 0.01)
    [cl] = c.tick(delay_of(NAME))
    assert cl.arbitration_id == 0x18EEFF1C
    # not arbitrary-address capable and a lower NAME holds the address: cannot claim
    c = AddressClaimer(FIXED, 0x1C)
    c.start(0.0)
    c.on_frame(claim(0x1C, FIXED - 1), 0.01)
    [cl] = c.tick(1.0)
    assert cl.arbitration_id == 0x18EEFFFE and c.state is ClaimState.CANNOT_CLAIM


def test_answers_request_for_claim():
    c = AddressClaimer(NAME, 0x1C)
    claimed(c)
    c.tick(0.5)
    [r] = c.on_frame(request(0x80), 1.0)
    assert r.arbitration_id == 0x18EEFF1C and bytes(r.data) == NAME.to_bytes(8, "little")
    [r] = c.on_frame(request(0x80, dest=0x1C), 1.0)            # destination specific, to us
    assert r.arbitration_id == 0x18EEFF1C
    assert c.on_frame(request(0x80, dest=0x33), 1.0) == []     # to someone else


def test_contention_we_win_with_lower_name():
    c = AddressClaimer(NAME, 0x1C)
    t = claimed(c)
    [r] = c.on_frame(claim(0x1C, NAME + 1), t + 0.1)
    assert r.arbitration_id == 0x18EEFF1C                       # re-claim, keep the address
    c.tick(t + 0.25)
    assert c.can_send and c.address == 0x1C


def test_contention_we_lose_and_move_when_arbitrary_capable():
    c = AddressClaimer(NAME, 0x1C, address_pool=range(128, 131))
    claimed(c)
    c.tick(0.5)
    c.on_frame(claim(128, NAME - 5), 0.5)                       # 128 is taken by a lower NAME
    [r] = c.on_frame(claim(0x1C, NAME - 1), 1.0)
    assert r.arbitration_id == 0x18EEFF00 | 129                 # next free address of the pool
    assert c.state is ClaimState.CLAIMING and not c.can_send
    c.tick(1.25)
    assert c.can_send and c.address == 129 and c.lost == 1


def test_contention_we_lose_without_arbitrary_capability():
    c = AddressClaimer(FIXED, 0x1C)
    t = claimed(c)
    [r] = c.on_frame(claim(0x1C, FIXED - 1), t + 0.1)
    assert r.arbitration_id == 0x18EEFFFE                       # cannot claim: from the null address
    assert c.state is ClaimState.CANNOT_CLAIM and not c.can_send and c.address == 0xFE
    c.tick(5.0)
    assert not c.can_send
    # answers requests with cannot claim, after a pseudo-random delay of 0..153 ms (J1939-81)
    replies = c.on_frame(request(0x80), 6.0)
    for k in range(1, 155):
        replies += c.tick(6.0 + k * 1e-3)
    [r] = replies
    assert r.arbitration_id == 0x18EEFFFE and r.timestamp <= 6.0 + 0.1535
    assert c.on_frame(claim(0x1D, FIXED + 7), 7.0) == []        # otherwise silent


def test_pool_exhausted_gives_cannot_claim():
    c = AddressClaimer(NAME, 0x1C, address_pool=[0x1C])
    t = claimed(c)
    [r] = c.on_frame(claim(0x1C, NAME - 1), t + 0.1)
    assert r.arbitration_id == 0x18EEFFFE and c.state is ClaimState.CANNOT_CLAIM


def test_own_claim_echo_and_others_cannot_claim_ignored():
    c = AddressClaimer(NAME, 0x1C)
    t = claimed(c)
    assert c.on_frame(claim(0x1C, NAME), t + 0.1) == []
    assert c.on_frame(claim(0xFE, NAME - 1), t + 0.1) == []
    c.tick(t + 0.3)
    assert c.can_send


def test_foreign_frame_with_our_address_triggers_reclaim_rate_limited():
    c = AddressClaimer(NAME, 0x1C, reclaim_interval=1.0)
    claimed(c)
    c.tick(0.5)
    foreign = can.Message(arbitration_id=0x0CF02A1C, data=bytes(8), is_extended_id=True)
    [r] = c.on_frame(foreign, 1.0)
    assert r.arbitration_id == 0x18EEFF1C
    assert c.on_frame(foreign, 1.5) == []
    assert len(c.on_frame(foreign, 2.1)) == 1 and c.conflicts == 3


def test_preferred_known_taken_at_start():
    c = AddressClaimer(NAME, 0x1C, address_pool=range(200, 202))
    c.on_frame(claim(0x1C, NAME - 1), 0.0)                      # heard before start
    [req] = c.start(0.1)
    [cl] = c.tick(0.1 + delay_of(NAME))
    assert cl.arbitration_id == 0x18EEFF00 | 200


def test_nack_for_unsupported_destination_specific_request():
    c = AddressClaimer(NAME, 0x1C)
    claimed(c)
    c.tick(0.5)
    [r] = c.on_frame(request(0x80, dest=0x1C, pgn=65242), 1.0)
    # PGN 59392 ACK/NACK from us: control 1 (NACK), 0xFF x3, address of the requester, PGN 65242
    assert r.arbitration_id == 0x18E8FF1C
    assert bytes(r.data) == bytes([1, 0xFF, 0xFF, 0xFF, 0x80]) + (65242).to_bytes(3, "little")
    assert c.on_frame(request(0x80, dest=0xFF, pgn=65242), 1.0) == []   # global requests: no NACK
