"""Reading CAN logs line by line, with errors that name the file and the line.

candump text (``candump -L``: ``(1.5) can0 0CF02A80#F07D...``, and candump's
default ``can0  0CF02A80   [8]  F0 7D ...``) is parsed here; the other
formats python-can reads (.asc, .blf, .trc, .csv, .mf4, .db) go through
``can.LogReader`` with its errors wrapped. Every problem is a `LogError`:
``FILE:LINE: problem`` (``FILE: problem`` when no line applies).

`LogScan` counts the frames of a candump file and checks every line before
any work is done (replay); `candump_frames` yields the frames and either
raises on the first bad line (strict) or counts the bad lines in a
`ReadStats` (decode).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from itertools import count, islice
from pathlib import Path

import can

# (1682437707.894858) can0 0CF02A80#F07D11223344FFFF   (candump -L; ## = CAN FD)
_RE_L = re.compile(r"^\s*\(\s*([0-9]+(?:\.[0-9]*)?)\s*\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#(#?)([0-9A-Fa-f]*)(R?)(?:\s+[RT])?\s*$")
# the lines canav and candump -L write, a subset of _RE_L's with the same groups but
# for the CAN FD and remote-frame ones (fd, rtr empty), matched in half its time
_RE_L_USUAL = re.compile(r"\(([0-9]+\.[0-9]*)\) (\S+) ([0-9A-Fa-f]{1,8})#([0-9A-Fa-f]*)(?: [RT])?\n?")
# lines of _RE_L_USUAL frames (an even number of hex digits), each ending in a newline:
# a batch of the lines of a file checked at once (scan_candump)
_RE_USUAL_LINES = re.compile(rb"(?:\([0-9]+\.[0-9]*\) \S+ [0-9A-Fa-f]{1,8}#(?:[0-9A-Fa-f]{2})*(?: [RT])?\n)*")
# can0  0CF02A80   [8]  F0 7D 11 ...   (candump; optionally preceded by (timestamp))
_RE_PLAIN = re.compile(r"^\s*(?:\(\s*([0-9]+(?:\.[0-9]*)?)\s*\)\s+)?(\S+)\s+([0-9A-Fa-f]{1,8})\s+\[(\d+)\]"
                       r"\s*((?:[0-9A-Fa-f]{2}\s*)*)$")

TEXT_SUFFIXES = (".log", ".candump", ".txt", "")
_AHEAD = 4096      # lines of a log file read at once


class LogError(ValueError):
    """A problem with a log file; str() is ``FILE:LINE: problem``."""

    def __init__(self, path: str, problem: str, line: int | None = None) -> None:
        self.path, self.problem, self.line = str(path), problem, line
        super().__init__(f"{path}:{line}: {problem}" if line is not None else f"{path}: {problem}")


def _problem(line: str) -> str:
    """Why a line is not a candump frame (for the error message)."""
    text = line.strip()
    shown = text if len(text) <= 48 else text[:45] + "..."
    m = re.match(r"^\s*\(\s*[0-9.]+\s*\)\s+\S+\s+([0-9A-Fa-f]+)#(#?)([0-9A-Fa-f]*)", line)
    if m and len(m.group(3)) % 2:
        return f"odd number of hex digits in the data (a cut line?): {shown!r}"
    return f"not a candump frame: {shown!r}"


def parse_line(line: str) -> can.Message | None:
    """One candump line (-L or default format) -> Message; None if it is not a frame."""
    m = _RE_L_USUAL.fullmatch(line)
    if m:
        ts, chan, cid, data = m.groups()
        if len(data) % 2:
            return None
        aid = int(cid, 16)
        return can.Message(float(ts), aid & 0x1FFFFFFF, len(cid) > 3, False,       # as below
                           bool(aid & 0x20000000), chan, None, bytearray.fromhex(data), False)
    m = _RE_L.match(line)
    if m:
        ts, chan, cid, fd, data, rtr = m.groups()
        if fd and data:
            data = data[1:]      # flags nibble of CAN FD
        if len(data) % 2:
            return None
        aid = int(cid, 16)
        # positional arguments (timestamp, arbitration_id, is_extended_id, is_remote_frame,
        # is_error_frame, channel, dlc, data, is_fd): half the cost of keywords; a bytearray
        # data is kept as it is (check=False, the default)
        return can.Message(float(ts), aid & 0x1FFFFFFF, len(cid) > 3, bool(rtr),
                           bool(aid & 0x20000000), chan, None, bytearray.fromhex(data),   # CAN_ERR_FLAG
                           bool(fd))
    m = _RE_PLAIN.match(line)
    if m:
        ts, chan, cid, _dlc, data = m.groups()
        return can.Message(timestamp=float(ts) if ts else 0.0, channel=chan, arbitration_id=int(cid, 16),
                           is_extended_id=len(cid) > 3, data=bytes.fromhex("".join(data.split())),
                           check=False)
    return None


@dataclass
class ReadStats:
    """What a lenient read skipped: bad lines (count, the first few with their numbers)."""

    lines: int = 0
    frames: int = 0
    bad: int = 0
    first_bad: list[tuple[int, str]] = field(default_factory=list)
    binary: bool = False

    def note(self, lineno: int, problem: str) -> None:
        self.bad += 1
        if len(self.first_bad) < 3:
            self.first_bad.append((lineno, problem))


def _text_lines(raw: Iterable[bytes], path: str, ahead: int = 1,
                first: int = 1) -> Iterator[tuple[int, str | None, bool]]:
    """(line number from `first`, text or None when not UTF-8, ends with newline).

    ahead: lines read at once. A file canav opened is read 4096 lines at a time; a
    stream (a pipe from candump) a line at a time, so that each line is handed on as
    soon as it arrives."""
    lineno = first - 1
    it = iter(raw)
    while batch := list(islice(it, ahead)):
        if ahead > 1:
            blob = b"".join(batch)
            if blob.isascii() and b"\x00" not in blob:
                # the usual case, a batch of plain ASCII lines: checked in one go and
                # handed on by zip (a generator step per line costs more than the check)
                yield from zip(count(lineno + 1), [b.decode("ascii") for b in batch],
                               [b.endswith(b"\n") for b in batch])
                lineno += len(batch)
                continue
        for b in batch:
            lineno += 1
            nl = b.endswith(b"\n")
            if b"\x00" in b:
                yield lineno, None, nl          # NUL: binary, whatever decodes as UTF-8
                continue
            try:
                yield lineno, b.decode("utf-8"), nl
            except UnicodeDecodeError:
                yield lineno, None, nl


def _open_log(path: str | Path):
    """The log file opened for binary reading; LogError naming it when it cannot be."""
    name = str(path)
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise LogError(name, "no such file") from None
    except IsADirectoryError:
        raise LogError(name, "is a directory, not a log file") from None
    except OSError as exc:
        raise LogError(name, f"cannot read: {exc.strerror or exc}") from None


def candump_frames(path: str | Path, strict: bool = True, stats: ReadStats | None = None,
                   stream: Iterable[bytes] | None = None) -> Iterator[can.Message]:
    """Frames of a candump text file (or of `stream`, lines of bytes, named `path`).

    strict: the first line that is not a frame raises LogError naming it; a last
    line without its newline that does not parse (a log cut while it was being
    written) is skipped and counted in stats. Not strict: bad lines are counted in
    `stats` and skipped. Blank lines and ``#`` comments are skipped either way.
    """
    stats = stats if stats is not None else ReadStats()
    name = str(path)
    fh = None
    ahead = 1
    if stream is None:
        fh = _open_log(path)
        stream, ahead = fh, _AHEAD
    try:
        for lineno, text, nl in _text_lines(stream, name, ahead):
            stats.lines = lineno
            if text is None:
                stats.binary = True
                problem = "not text (a binary file, not a candump log)"
                if strict:
                    raise LogError(name, problem, lineno)
                stats.note(lineno, problem)
                continue
            if text[:1] != "(":         # a candump -L frame: neither blank nor a comment
                s = text.strip()
                if not s or s.startswith("#"):
                    continue
            msg = parse_line(text)
            if msg is None:
                s = text.strip()
                problem = _problem(text)
                if strict and nl:
                    raise LogError(name, problem, lineno)
                if not nl:
                    problem = f"incomplete last line (the log was cut?): {s[:40]!r}"
                stats.note(lineno, problem)
                continue
            stats.frames += 1
            yield msg
    finally:
        if fh is not None:
            fh.close()


def _is_frame(text: str) -> bool:
    """parse_line(text) is not None, without building the Message (the line check)."""
    m = _RE_L_USUAL.fullmatch(text)
    if m:
        return not len(m.group(4)) % 2
    m = _RE_L.match(text)
    if m:
        data = m.group(5)
        return not (len(data) - (1 if m.group(4) and data else 0)) % 2
    return _RE_PLAIN.match(text) is not None


def scan_candump(path: str | Path) -> ReadStats:
    """Check every line of a candump file before the work starts (LogError on the
    first bad one, or when the file holds no frame at all); the stats count them.
    The same rules as candump_frames(strict=True), without building the frames."""
    stats = ReadStats()
    name = str(path)
    fh = _open_log(path)
    with fh:
        for batch in iter(lambda: list(islice(fh, _AHEAD)), []):
            blob = b"".join(batch)
            if blob.isascii() and b"\x00" not in blob and _RE_USUAL_LINES.fullmatch(blob):
                # every line a usual frame line, checked by one match (the usual case)
                stats.frames += len(batch)
                stats.lines += len(batch)
                continue
            for lineno, text, nl in _text_lines(batch, name, len(batch), first=stats.lines + 1):
                stats.lines = lineno
                if text is None:
                    raise LogError(name, "not text (a binary file, not a candump log)", lineno)
                if _is_frame(text):
                    stats.frames += 1
                    continue
                s = text.strip()
                if not s or s.startswith("#"):
                    continue
                if nl:
                    raise LogError(name, _problem(text), lineno)
                stats.note(lineno, f"incomplete last line (the log was cut?): {s[:40]!r}")
    if stats.frames == 0:
        raise LogError(name, "empty: no CAN frames" if stats.lines == 0 and not stats.bad
                       else "no candump frames in the file")
    return stats


def is_text_log(path: str | Path) -> bool:
    return str(path) == "-" or Path(path).suffix.lower() in TEXT_SUFFIXES \
        or Path(path).suffix.lower() not in can.io.MESSAGE_READERS


def other_frames(path: str | Path) -> Iterator[can.Message]:
    """Frames of a python-can log format (.asc, .blf, ...), errors as LogError."""
    name = str(path)
    p = Path(path)
    if not p.exists():
        raise LogError(name, "no such file")
    if p.is_dir():
        raise LogError(name, "is a directory, not a log file")
    n = 0
    try:
        for msg in can.LogReader(name):
            n += 1
            yield msg
    except Exception as exc:            # noqa: BLE001 - python-can's readers fail in many ways on a bad file
        where = f"after {n} frames" if n else "at the start"
        raise LogError(name, f"cannot read as a {p.suffix} log ({where}): {type(exc).__name__}: {exc}") from None
    if n == 0:
        raise LogError(name, f"no CAN frames in this {p.suffix} log")


def frames(path: str | Path, strict: bool = True, stats: ReadStats | None = None) -> Iterator[can.Message]:
    """Frames of any log canav reads ('-' = standard input, candump text)."""
    if str(path) == "-":
        buf = getattr(sys.stdin, "buffer", None)
        stream = buf if buf is not None else (line.encode("utf-8", "surrogateescape") for line in sys.stdin)
        return candump_frames("<stdin>", strict, stats, stream=stream)
    if is_text_log(path):
        return candump_frames(path, strict, stats)
    return other_frames(path)
