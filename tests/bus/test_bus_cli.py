"""`canav decode` on candump -L text, standard input and python-can log formats."""

from __future__ import annotations

import io
import json
import struct

import can
import pytest

from bus_helpers import fast_packet_frames
from canav.bus.cli import parse_line
from canav.cli import main

# ARI from 0x80: pitch +10 deg/s (33280), roll -5 (31360), yaw 0.5 (32064), FOMs 0/1/0 -> 0xC4, 5 ms -> 10
ARI = struct.pack("<HHHBB", 33280, 31360, 32064, 0xC4, 10)
GNSS = struct.pack("<BHIqqqBBBhhiB", 3, 19700, 432001234, 521234567891234567, 49876543210987654, 45678901,
                   0x40, 0xFD, 14, 85, 152, 4711, 0)


def _log(tmp_path):
    lines = [f"(1700000000.000100) can0 0CF02A80#{ARI.hex().upper()}"]
    for i, d in enumerate(fast_packet_frames(GNSS, 1)):
        lines.append(f"(1700000000.{200 + i:06d}) can0 0DF8051C#{d.hex().upper()}")
    lines.append("(1700000000.300000) can0 18FEF100#0102030405060708")   # EEC? not ours: raw
    lines.append("(1700000000.400000) can0 123#0102")                    # 11-bit frame: raw
    lines.append("garbage line")
    p = tmp_path / "cap.log"
    p.write_text("\n".join(lines) + "\n")
    return p


def _json(capsys):
    return [json.loads(x) for x in capsys.readouterr().out.splitlines()]


def test_decode_json(tmp_path, capsys):
    assert main(["decode", str(_log(tmp_path)), "--json"]) == 0
    recs = _json(capsys)
    assert [r["name"] for r in recs] == ["ARI", "GnssPositionData", None, None]
    ari = recs[0]
    assert (ari["pgn"], ari["source"], ari["priority"]) == (61482, 0x80, 3)
    assert ari["signals"]["PitchRate"] == {"value": 10.0, "unit": "deg/s"}
    assert ari["signals"]["RollRateFom"]["text"] == "Degraded"
    g = recs[1]
    assert g["transport"] == "fast_packet" and g["source"] == 0x1C
    assert g["signals"]["NumberOfSvs"]["value"] == 14 and g["signals"]["Method"]["text"] == "RtkFixed"
    assert g["signals"]["Latitude"]["value"] == pytest.approx(52.1234567891234567, abs=1e-12)
    assert recs[2]["pgn"] == 65265 and recs[2]["data"] == "01 02 03 04 05 06 07 08"
    assert recs[3]["pgn"] is None and "29-bit" in recs[3]["error"]


def test_filters(tmp_path, capsys):
    main(["decode", str(_log(tmp_path)), "--json", "--pgn", "129029"])
    assert [r["pgn"] for r in _json(capsys)] == [129029]
    main(["decode", str(_log(tmp_path)), "--json", "--source", "0x80"])
    assert [r["name"] for r in _json(capsys)] == ["ARI"]


def test_text_output_from_stdin(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(_log(tmp_path).read_text()))
    assert main(["decode", "-"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 4
    assert "ARI" in out[0] and "PitchRate=10 deg/s" in out[0] and "RollRateFom=Degraded" in out[0]
    assert "GnssPositionData (fast_packet)" in out[1] and "GeoidalSeparation=47.11 m" in out[1]
    assert "unknown [01 02 03 04 05 06 07 08]" in out[2]


def test_python_can_formats(tmp_path, capsys):
    path = tmp_path / "cap.asc"
    with can.Logger(str(path)) as log:
        log.on_message_received(can.Message(timestamp=1.0, arbitration_id=0x0CF02A80, data=ARI, is_extended_id=True))
    main(["decode", str(path), "--json"])
    [r] = _json(capsys)
    assert r["name"] == "ARI" and r["signals"]["YawRate"]["value"] == 0.5


def test_parse_plain_candump_line():
    m = parse_line("  can0  0CF02A80   [8]  00 82 80 7A 40 7D C4 0A")
    assert m.arbitration_id == 0x0CF02A80 and m.is_extended_id and bytes(m.data) == ARI
    m = parse_line("(1.5) vcan0 18EAFFFE#00EE00")
    assert m.timestamp == 1.5 and bytes(m.data) == b"\x00\xee\x00"
    assert parse_line("not a frame") is None
    m = parse_line("(2.0) can0 20000004#0004000000000000")       # CAN_ERR_FLAG set: error frame
    assert m.is_error_frame and m.arbitration_id == 4
    m = parse_line("(2.0) can0 123##1AABB")                       # CAN FD: flags nibble, then data
    assert m.is_fd and bytes(m.data) == b"\xaa\xbb"


def test_bad_dbc_option(tmp_path, capsys):
    assert main(["decode", str(_log(tmp_path)), "--dbc", str(tmp_path / "none.dbc")]) == 2


def test_missing_file(capsys):
    assert main(["decode", "/nonexistent/file.log"]) == 2


def test_entry_point_reads_a_pipe(tmp_path):
    """`... | canav decode -` through the real entry point, as a separate process."""
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "canav.cli", "decode", "-", "--json"], input=_log(tmp_path).read_text(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert [json.loads(x)["name"] for x in r.stdout.splitlines()] == ["ARI", "GnssPositionData", None, None]
