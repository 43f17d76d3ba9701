"""`canav decode`: print CAN frames decoded with canav's DBC.

    canav decode capture.log               # candump -L log (or .asc .blf .csv .trc .mf4 .db)
    candump -L can0 | canav decode -       # live, from standard input
    canav decode capture.log --json --pgn 129029 --source 0x1c

Each frame is shown with its PGN, source, message and signal names, values and
units; NMEA 2000 fast-packet messages and ISO 11783-3 BAM transfers are shown
once, reassembled; frames of unknown PGNs are shown raw, never dropped.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO

import can
import cantools

from canav.bus import j1939 as J
from canav.bus.dbc import PgnIndex, load_database
from canav.bus.errors import DecodeError
from canav.bus.fastpacket import FastPacketAssembler
from canav.bus.tp import BamAssembler

# (1682437707.894858) can0 0CF02A80#F07D11223344FFFF   (candump -L; ## = CAN FD)
_RE_L = re.compile(r"^\s*\(\s*([0-9.]+)\s*\)\s+(\S+)\s+([0-9A-Fa-f]+)#(#?)([0-9A-Fa-f]*)(R?)")
# can0  0CF02A80   [8]  F0 7D 11 ...   (candump; optionally preceded by (timestamp))
_RE_PLAIN = re.compile(r"^\s*(?:\(\s*([0-9.]+)\s*\)\s+)?(\S+)\s+([0-9A-Fa-f]+)\s+\[(\d+)\]\s*((?:[0-9A-Fa-f]{2}\s*)*)")


def parse_line(line: str) -> can.Message | None:
    """One candump line (-L or default format) -> Message; None if it is not a frame."""
    m = _RE_L.match(line)
    if m:
        ts, chan, cid, fd, data, rtr = m.groups()
        if fd and data:
            data = data[1:]      # flags nibble of CAN FD
        aid = int(cid, 16)
        return can.Message(timestamp=float(ts), channel=chan, arbitration_id=aid & 0x1FFFFFFF,
                           is_extended_id=len(cid) > 3, data=bytes.fromhex(data),
                           is_remote_frame=bool(rtr), is_fd=bool(fd),
                           is_error_frame=bool(aid & 0x20000000), check=False)   # CAN_ERR_FLAG
    m = _RE_PLAIN.match(line)
    if m:
        ts, chan, cid, _dlc, data = m.groups()
        return can.Message(timestamp=float(ts) if ts else 0.0, channel=chan, arbitration_id=int(cid, 16),
                           is_extended_id=len(cid) > 3, data=bytes.fromhex("".join(data.split())),
                           check=False)
    return None


def read_lines(stream: Iterable[str]) -> Iterator[can.Message]:
    for line in stream:
        msg = parse_line(line)
        if msg is not None:
            yield msg


def read_frames(path: str) -> Iterator[can.Message]:
    """Frames of a log file ('-' = standard input); python-can readers by extension,
    candump text otherwise."""
    if path == "-":
        yield from read_lines(sys.stdin)
        return
    suffix = Path(path).suffix.lower()
    if suffix in can.io.MESSAGE_READERS and suffix != ".log":
        yield from can.LogReader(path)
        return
    with open(path, encoding="utf-8", errors="replace") as f:
        yield from read_lines(f)


def _int(text: str) -> int:
    return int(text, 0)


class FrameDecoder:
    """Frame -> list of decoded records (dicts); stateful for fast packet and BAM."""

    def __init__(self, index: PgnIndex | None = None) -> None:
        self.index = index or PgnIndex(load_database())
        self.fast = FastPacketAssembler()
        self.bam = BamAssembler()
        self._fast_pgns = {p for p in self.index if self.index[p].length > 8 and p >= 0x1F000}

    def records(self, msg: can.Message) -> list[dict[str, Any]]:
        aid = msg.arbitration_id
        base: dict[str, Any] = {"t": msg.timestamp, "id": f"{aid:08X}" if msg.is_extended_id else f"{aid:03X}"}
        if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return [dict(base, pgn=None, source=None, name=None, data=bytes(msg.data).hex(" ").upper(),
                         error="not a 29-bit data frame")]
        pgn, sa = J.pgn_of(aid), J.source_of(aid)
        base.update(pgn=pgn, source=sa, dest=J.destination_of(aid), priority=J.priority_of(aid))
        data = bytes(msg.data)
        if pgn in (J.PGN_TP_CM, J.PGN_TP_DT):
            done = self.bam.feed(pgn, sa, base["dest"], data, msg.timestamp)
            if done is None:
                return []
            inner, payload = done
            return [self._decode(dict(base, pgn=inner, transport="bam"), inner, payload)]
        if pgn in self._fast_pgns:
            payload = self.fast.feed(pgn, sa, data, msg.timestamp)
            if payload is None:
                return []
            return [self._decode(dict(base, transport="fast_packet"), pgn, payload)]
        return [self._decode(base, pgn, data)]

    def _decode(self, rec: dict[str, Any], pgn: int, data: bytes) -> dict[str, Any]:
        rec["data"] = data.hex(" ").upper()
        if pgn not in self.index:
            rec["name"] = None
            return rec
        codec = self.index.codec(pgn)
        rec["name"] = codec.name
        try:
            rec["signals"] = {n: ({"value": v, "unit": u, "text": x} if x is not None else {"value": v, "unit": u})
                              for n, v, u, x in codec.describe(data)}
        except DecodeError as exc:
            rec["error"] = str(exc)
        return rec


def format_record(rec: dict[str, Any]) -> str:
    head = f"({rec['t']:.6f}) {rec['id']:>8}"
    if rec.get("pgn") is None:
        return f"{head} {'':>6} raw [{rec['data']}] {rec.get('error', '')}".rstrip()
    head += f" PGN {rec['pgn']:>6} SA 0x{rec['source']:02X} P{rec['priority']}"
    if rec.get("name") is None:
        return f"{head} unknown [{rec['data']}]"
    parts = []
    for n, f in rec.get("signals", {}).items():
        if "text" in f:
            parts.append(f"{n}={f['text']}")
        else:
            v = f["value"]
            v = f"{v:.9g}" if isinstance(v, float) else v
            parts.append(f"{n}={v}{(' ' + f['unit']) if f['unit'] else ''}")
    tail = f" {rec['error']} [{rec['data']}]" if "error" in rec else ""
    via = f" ({rec['transport']})" if "transport" in rec else ""
    return f"{head} {rec['name']}{via}: " + ", ".join(parts) + tail


def run(args: argparse.Namespace, out: TextIO | None = None) -> int:
    out = out or sys.stdout
    try:
        index = PgnIndex(load_database(args.dbc)) if args.dbc else None
    except (OSError, ValueError, cantools.database.UnsupportedDatabaseFormatError) as exc:
        print(f"canav decode: cannot use DBC {args.dbc}: {exc}", file=sys.stderr)
        return 2
    dec = FrameDecoder(index)
    pgns = set(args.pgn or ())
    sources = set(args.source or ())
    n = 0
    try:
        for msg in read_frames(args.file):
            for rec in dec.records(msg):
                if pgns and rec.get("pgn") not in pgns:
                    continue
                if sources and rec.get("source") not in sources:
                    continue
                n += 1
                out.write((json.dumps(rec) if args.json else format_record(rec)) + "\n")
            if args.file == "-":
                out.flush()
    except FileNotFoundError as exc:
        print(f"canav decode: {exc}", file=sys.stderr)
        return 2
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser("decode", help="decode CAN frames (candump -L or python-can logs) with canav's DBC",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", help="log file, or - for standard input (candump -L can0 | canav decode -)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--pgn", type=_int, action="append", help="show only this PGN (repeatable; 0x.. allowed)")
    p.add_argument("--source", type=_int, action="append", help="show only this source address (repeatable)")
    p.add_argument("--dbc", help="another DBC file instead of canav's")
    p.set_defaults(func=run)
    return p
