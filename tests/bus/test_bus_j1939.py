"""29-bit identifiers, vectors from the J1939-21 bit layout."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from canav.bus.j1939 import destination_of, is_pdu1, make_id, pgn_of, priority_of, source_of


def test_vectors():
    # 0x0CF02A80: priority 3 (0x0C >> 2), PF 0xF0 >= 240 -> PGN 0xF02A = 61482, SA 0x80
    assert (pgn_of(0x0CF02A80), source_of(0x0CF02A80), priority_of(0x0CF02A80)) == (61482, 0x80, 3)
    # 0x09F8011C: priority 2, DP 1, PF 0xF8, PS 0x01 -> 0x1F801 = 129025
    assert (pgn_of(0x09F8011C), priority_of(0x09F8011C)) == (129025, 2)
    # PDU1 0x0CAD1C80: PF 0xAD < 240, PS = destination 0x1C, PGN 0xAD00 = 44288
    assert (pgn_of(0x0CAD1C80), destination_of(0x0CAD1C80)) == (44288, 0x1C)
    assert destination_of(0x0CF02A80) == 0xFF
    assert make_id(129025, 0x80, 2) == 0x09F80180
    assert make_id(44288, 0x80, 3, dest=0x1C) == 0x0CAD1C80
    assert make_id(59904, 0xFE, 6) == 0x18EAFFFE
    assert is_pdu1(59904) and not is_pdu1(65267)


def test_bad_arguments():
    for args in [(0x40000, 1), (61482, 256), (61482, 1, 8), (44288 | 0x12, 1)]:
        with pytest.raises(ValueError):
            make_id(*args)


@given(st.integers(0, 0x3FFFF), st.integers(0, 255), st.integers(0, 7), st.integers(0, 255))
def test_round_trip(pgn, sa, prio, dest):
    if is_pdu1(pgn):
        pgn &= 0x3FF00
    cid = make_id(pgn, sa, prio, dest)
    assert cid < 1 << 29
    assert (pgn_of(cid), source_of(cid), priority_of(cid)) == (pgn, sa, prio)
    assert destination_of(cid) == (dest if is_pdu1(pgn) else 0xFF)
