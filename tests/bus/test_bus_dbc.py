"""The DBC: loads cleanly in cantools and canmatrix, covers every PGN of the issue,
and our compiled codecs agree with cantools' own decoder and encoder."""

from __future__ import annotations

import logging
import math
import warnings
from pathlib import Path

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canav.bus import j1939 as J
from canav.bus.dbc import PgnIndex, dbc_path, default_index, load_database

REPO_DBC = Path(__file__).resolve().parents[2] / "dbc" / "canav.dbc"
ISSUE_PGNS = {61482, 61485, 61481, 129025, 129026, 129029, 129539, 65096, 65097,   # inputs
              127250, 127251, 127257, 129283, 65256, 65267, 44288}                 # outputs


def test_loads_in_cantools_without_warnings(caplog):
    caplog.set_level(logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        db = cantools.database.load_file(str(REPO_DBC), strict=True)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert all(m.protocol == "j1939" and m.is_extended_frame for m in db.messages)
    assert db.dbc.attribute_definitions["VFrameFormat"].default_value == "J1939PG"


def test_every_pgn_present_and_status_is_proprietary_pdu2():
    idx = default_index()
    assert ISSUE_PGNS <= set(idx)
    status = idx[J.PGN_CANAV_STATUS]
    pf = (J.PGN_CANAV_STATUS >> 8) & 0xFF
    assert pf == 0xFF and not J.is_pdu1(J.PGN_CANAV_STATUS)          # proprietary B: 0xFF00-0xFFFF
    assert status.length == 8
    assert idx[J.PGN_GNSS_POSITION].length == 43                      # 129029 reassembled payload


def test_package_copy_is_the_repo_dbc():
    assert dbc_path().read_bytes() == REPO_DBC.read_bytes()
    assert load_database() is load_database()                         # cached


def test_second_parser_canmatrix_reads_the_same_layouts(caplog):
    import canmatrix.formats
    caplog.set_level(logging.WARNING)
    cm = canmatrix.formats.loadp_flat(str(REPO_DBC))
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]
    db = load_database()
    assert {f.name for f in cm.frames} == {m.name for m in db.messages}
    for m in db.messages:
        f = cm.frame_by_name(m.name)
        assert f.is_j1939
        assert f.arbitration_id.pgn == J.pgn_of(m.frame_id)
        assert f.size == m.length
        for s in m.signals:
            cs = f.signal_by_name(s.name)
            assert (cs.start_bit, cs.size, cs.is_signed, cs.is_little_endian) == (s.start, s.length, s.is_signed, True)
            assert float(cs.factor) == pytest.approx(s.scale, rel=1e-12)
            assert float(cs.offset) == pytest.approx(s.offset, rel=1e-12)
            assert float(cs.max) == pytest.approx(s.maximum, rel=1e-12)
            assert cs.unit == (s.unit or "")


def test_index_ignores_priority_and_source():
    idx = PgnIndex()
    assert idx.for_id(0x0CF02A80).name == "ARI"
    assert idx.for_id(0x18F02A33).name == "ARI"       # other priority and source
    assert idx.for_id(0x0CAD1C80).name == "GuidanceSystemCommand"   # PDU1 with a destination
    assert idx.for_id(0x18FEF100) is None
    assert 61482 in idx and 65265 not in idx


_MESSAGES = [m for m in load_database().messages]


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(_MESSAGES), st.data())
def test_compiled_decoder_agrees_with_cantools(message, data):
    """Random bytes: where the raw value is in range our value equals cantools';
    where it is not, ours is None."""
    payload = data.draw(st.binary(min_size=message.length, max_size=message.length))
    ours = default_index().codec(J.pgn_of(message.frame_id))
    theirs = message.decode(payload, decode_choices=False, scaling=True)
    raw = message.decode(payload, decode_choices=False, scaling=False)
    for s in message.signals:
        v = ours.decode(payload)[s.name]
        in_range = s.minimum - 1e-9 * abs(s.minimum) <= theirs[s.name] <= s.maximum + 1e-9 * abs(s.maximum)
        if in_range:
            assert v == pytest.approx(theirs[s.name], rel=1e-12, abs=1e-12), s.name
        else:
            assert v is None, (s.name, raw[s.name])


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(_MESSAGES), st.data())
def test_compiled_encoder_agrees_with_cantools(message, data):
    """In-range values: our bytes equal cantools' encode with J1939 padding (unused bits 1)."""
    codec = default_index().codec(J.pgn_of(message.frame_id))
    values = {}
    for s in codec.signals:
        raw = data.draw(st.integers(s.raw_lo, s.raw_hi))
        values[s.name] = s.physical(raw)
    ours = codec.encode(values)
    theirs = message.encode(values, scaling=True, padding=True, strict=False)
    assert ours == theirs
    assert codec.decode(ours) == pytest.approx(values, rel=1e-12, abs=1e-12)


def test_not_available_encoding_and_padding():
    ari = default_index().codec(J.PGN_ARI)
    assert ari.encode({}) == b"\xff" * 8              # every field n/a, reserved bits 1
    pos = default_index().codec(J.PGN_POSITION_RAPID)
    assert pos.encode({"Latitude": math.nan, "Longitude": None}) == b"\xff\xff\xff\x7f" * 2
    with pytest.raises(KeyError):
        pos.encode({"Latitud": 1.0})


def test_rounding_to_nearest_and_saturation():
    c = default_index().codec(J.PGN_VESSEL_HEADING)
    i = c.index("Heading")
    assert c.decode(c.encode({"Heading": 0.00014}))["Heading"] == pytest.approx(0.0001)   # 1.4 -> 1
    assert c.decode(c.encode({"Heading": 0.00016}))["Heading"] == pytest.approx(0.0002)   # 1.6 -> 2
    assert c.signal("Heading").raw(c.encode({"Heading": 100.0})) == 65532                 # max 6.5532
    assert c.signal("Heading").raw(c.encode({"Heading": -1.0})) == 0
    assert c.signal("Heading").raw(c.encode({"Heading": math.inf})) == 65532
    assert i == 1


def test_status_of_raw_values():
    ari = default_index().codec(J.PGN_ARI).signal("PitchRate")
    assert ari.status(0x7D00) == "ok"
    assert ari.status(0xFFFF) == "not_available" and ari.status(0xFF12) == "not_available"
    assert ari.status(0xFE00) == "error" and ari.status(0xFE34) == "error"
    assert ari.status(0xFB00) == "out_of_range"


def test_installed_layout_finds_the_package_copy(tmp_path):
    """A copy of the package alone (as pip installs it, symlink resolved, no repo
    around it) loads its own DBC."""
    import shutil
    import subprocess
    import sys

    pkg = Path(__file__).resolve().parents[2] / "canav"
    shutil.copytree(pkg, tmp_path / "canav", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__"))
    code = ("from canav.bus.dbc import dbc_path, load_database; p = dbc_path(); "
            "print(p); assert len(load_database().messages) > 15")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(tmp_path / "canav" / "data" / "canav.dbc")
