"""The DBC (dbc/canav.dbc) and the codecs compiled from it.

The DBC is the single source of every layout, scaling, unit, range and value
table. Two things are built from it here:

* `PgnIndex`: PGN -> cantools Message. cantools looks messages up by their exact
  identifier; on a J1939 bus priority and source address vary, so the index
  keys on the PGN only.
* `MessageCodec`: a fast encoder/decoder compiled from the cantools signal
  definitions of one message (start bit, length, signedness, scale, offset,
  minimum/maximum and the NotAvailable entry of its value table). The compiled
  functions are generated Python source, one line per signal, so that decoding
  an 8-byte frame costs a few microseconds instead of cantools' generic path.
  Nothing in them is typed in by hand: regenerate by editing the DBC.

Conventions taken from the DBC:
* A raw value outside the signal's [minimum|maximum] decodes to None ("no
  value"): the J1939 error and not-available ranges and the NMEA 2000 reserved
  top values all lie outside the valid range.
* None or NaN encodes to the signal's "NotAvailable" value-table entry (or all
  ones when it has none). Finite values are rounded to the nearest raw step and
  saturate at the valid range. Bits no signal covers are sent as 1.
* The SI variants convert the DBC's unit (deg, deg/s, km/h, ms, 1/km, min) to SI
  with the factors of UNIT_TO_SI, so that samples carry radians, seconds, 1/m.
"""

from __future__ import annotations

import functools
import importlib.resources
import math
from collections.abc import Iterator, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import cantools

from canav.bus.errors import DecodeError
from canav.bus.j1939 import pgn_of, priority_of

# DBC unit string -> factor to SI (value_si = value_dbc * factor)
UNIT_TO_SI: dict[str, float] = {
    "": 1.0,
    "deg": math.pi / 180.0,
    "deg/s": math.pi / 180.0,
    "rad": 1.0,
    "rad/s": 1.0,
    "m": 1.0,
    "m/s": 1.0,
    "m/s^2": 1.0,
    "s": 1.0,
    "ms": 1e-3,
    "km/h": 1.0 / 3.6,
    "1/km": 1e-3,
    "min": 60.0,
    "days": 1.0,
}
SI_UNIT: dict[str, str] = {
    "deg": "rad", "deg/s": "rad/s", "ms": "s", "km/h": "m/s", "1/km": "1/m", "min": "s",
}

_REPO_DBC = Path(__file__).resolve().parents[2] / "dbc" / "canav.dbc"


def dbc_path() -> Path:
    """Path of canav's DBC: the package copy (installed or editable), else the repo's."""
    try:
        res = importlib.resources.files("canav").joinpath("data", "canav.dbc")
        if res.is_file():
            return Path(str(res))
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        pass
    if _REPO_DBC.is_file():
        return _REPO_DBC
    raise FileNotFoundError("canav.dbc not found in the package data nor in the repository")


@functools.lru_cache(maxsize=8)
def _load(path: str) -> cantools.database.can.Database:
    return cantools.database.load_file(path, database_format="dbc", strict=True)


def load_database(path: str | Path | None = None) -> cantools.database.can.Database:
    """Load a DBC (default: canav's). Cached per path; treat the result as read-only."""
    return _load(str(Path(path) if path is not None else dbc_path()))


def _exact(x: float | int) -> Fraction:
    return Fraction(repr(x)) if isinstance(x, float) else Fraction(x)


class SignalCodec:
    """One signal's bit field, scaling, valid raw range and n/a code."""

    __slots__ = ("name", "start", "length", "signed", "scale", "offset", "unit", "si_unit",
                 "si_factor", "choices", "raw_min", "raw_max", "raw_lo", "raw_hi", "na_raw",
                 "is_integer", "minimum", "maximum", "comment")

    def __init__(self, sig: Any) -> None:
        if sig.byte_order != "little_endian":
            raise ValueError(f"signal {sig.name}: only little-endian (Intel) signals are supported")
        if sig.is_float:
            raise ValueError(f"signal {sig.name}: IEEE float signals are not supported")
        self.name: str = sig.name
        self.start: int = sig.start
        self.length: int = sig.length
        self.signed: bool = sig.is_signed
        self.scale = sig.scale
        self.offset = sig.offset
        self.unit: str = sig.unit or ""
        self.si_factor: float = UNIT_TO_SI.get(self.unit, 1.0)
        self.si_unit: str = SI_UNIT.get(self.unit, self.unit)
        self.comment: str = sig.comment or ""
        self.choices: dict[int, str] = {int(k): str(v) for k, v in (sig.choices or {}).items()}
        if self.signed:
            self.raw_min, self.raw_max = -(1 << (self.length - 1)), (1 << (self.length - 1)) - 1
        else:
            self.raw_min, self.raw_max = 0, (1 << self.length) - 1
        scale, offset = _exact(self.scale), _exact(self.offset)
        lo, hi = self.raw_min, self.raw_max
        if sig.minimum is not None:
            lo = max(lo, math.ceil((_exact(sig.minimum) - offset) / scale))
        if sig.maximum is not None:
            hi = min(hi, math.floor((_exact(sig.maximum) - offset) / scale))
        if lo > hi:
            raise ValueError(f"signal {sig.name}: empty valid range")
        self.raw_lo, self.raw_hi = lo, hi
        na = [k for k, v in self.choices.items() if v == "NotAvailable"]
        self.na_raw: int = na[0] if na else self.raw_max
        self.is_integer: bool = self.scale == 1 and self.offset == 0
        self.minimum = self.physical(lo)
        self.maximum = self.physical(hi)

    def physical(self, raw: int) -> float | int:
        """Value of a raw number in the DBC's unit (no range check)."""
        if self.is_integer:
            return raw
        return raw * self.scale + self.offset

    def raw(self, data: bytes | bytearray) -> int:
        v = (int.from_bytes(data, "little") >> self.start) & ((1 << self.length) - 1)
        if self.signed and v >> (self.length - 1):
            v -= 1 << self.length
        return v

    def status(self, raw: int) -> str:
        """'ok', 'not_available', 'error' or 'out_of_range' for a raw value."""
        if self.raw_lo <= raw <= self.raw_hi:
            return "ok"
        name = self.choices.get(raw)
        if name == "NotAvailable":
            return "not_available"
        if name == "Error":
            return "error"
        # J1939 ranges: 0xFE.. error indicator, 0xFF.. not available
        if not self.signed and self.length >= 8:
            top = raw >> (self.length - 8)
            if top == 0xFF:
                return "not_available"
            if top == 0xFE:
                return "error"
        return "out_of_range"


def _gen_decoder(sigs: Sequence[SignalCodec], si: bool) -> Any:
    lines = ["def decode(data):", "    v = int.from_bytes(data, 'little')"]
    for i, s in enumerate(sigs):
        mask = (1 << s.length) - 1
        lines.append(f"    r = (v >> {s.start}) & {mask}" if s.start else f"    r = v & {mask}")
        if s.signed:
            lines.append(f"    if r > {s.raw_max}: r -= {1 << s.length}")
        conds = []
        if s.raw_lo > s.raw_min:
            conds.append(f"{s.raw_lo} <= r")
        if s.raw_hi < s.raw_max:
            conds.append(f"r <= {s.raw_hi}")
        k = s.si_factor if si else 1.0
        if s.is_integer and k == 1.0:
            expr = "r"
        else:
            expr = "r"
            if s.scale != 1:
                expr = f"r * {float(s.scale)!r}"
            if s.offset != 0:
                expr = f"({expr} + {float(s.offset)!r})"
            if k != 1.0:
                expr = f"({expr}) * {k!r}"
            elif s.scale == 1 and s.offset == 0:
                expr = "float(r)"
        if conds:
            lines.append(f"    x{i} = {expr} if {' and '.join(conds)} else None")
        else:
            lines.append(f"    x{i} = {expr}")
    lines.append("    return (" + "".join(f"x{i}, " for i in range(len(sigs))) + ")")
    ns: dict[str, Any] = {}
    exec(compile("\n".join(lines), "<canav.dbc decoder>", "exec"), ns)  # noqa: S102
    return ns["decode"]


def _gen_encoder(sigs: Sequence[SignalCodec], length: int, padding: int, si: bool) -> Any:
    lines = ["def encode(values):", f"    v = {padding}"]
    for i, s in enumerate(sigs):
        k = s.si_factor if si else 1.0
        lines.append(f"    x = values[{i}]")
        lines.append(f"    if x is None or x != x: r = {s.na_raw & ((1 << s.length) - 1)}")
        lines.append("    else:")
        if s.is_integer and k == 1.0:
            lines.append(f"        r = {s.raw_hi} if x >= {s.raw_hi} else ({s.raw_lo} if x <= {s.raw_lo} else int(_floor(x + 0.5)))")
        else:
            y = "x"
            if k != 1.0:
                y = f"x / {k!r}"
            if s.offset != 0:
                y = f"({y} - {float(s.offset)!r})"
            if s.scale != 1:
                y = f"{y} / {float(s.scale)!r}"
            lines.append(f"        y = {y}")
            lines.append(f"        r = {s.raw_hi} if y >= {s.raw_hi} else ({s.raw_lo} if y <= {s.raw_lo} else int(_floor(y + 0.5)))")
        if s.signed:
            lines.append(f"        if r < 0: r += {1 << s.length}")
        lines.append(f"    v |= r << {s.start}" if s.start else "    v |= r")
    lines.append(f"    return v.to_bytes({length}, 'little')")
    ns: dict[str, Any] = {"_floor": math.floor}
    exec(compile("\n".join(lines), "<canav.dbc encoder>", "exec"), ns)  # noqa: S102
    return ns["encode"]


class MessageCodec:
    """Encoder/decoder of one DBC message, compiled from its signals.

    values(data)      -> tuple of SI values in signal order (None = no value)
    values_native(data) -> the same in the DBC's units
    encode_si(seq) / encode_native(seq) -> bytes of `length`; seq in signal order
    decode(data, si=False) -> {name: value};  encode(mapping, si=False) -> bytes
    """

    def __init__(self, message: Any) -> None:
        self.message = message
        self.name: str = message.name
        self.frame_id: int = message.frame_id
        self.pgn: int = pgn_of(message.frame_id)
        self.priority: int = priority_of(message.frame_id)
        self.length: int = message.length
        self.comment: str = message.comment or ""
        self.signals: tuple[SignalCodec, ...] = tuple(SignalCodec(s) for s in message.signals)
        self.names: tuple[str, ...] = tuple(s.name for s in self.signals)
        self._pos = {n: i for i, n in enumerate(self.names)}
        self._name_set = frozenset(self.names)
        used = 0
        for s in self.signals:
            used |= ((1 << s.length) - 1) << s.start
        padding = ((1 << (8 * self.length)) - 1) & ~used
        self.values = _gen_decoder(self.signals, si=True)
        self.values_native = _gen_decoder(self.signals, si=False)
        self.encode_si = _gen_encoder(self.signals, self.length, padding, si=True)
        self.encode_native = _gen_encoder(self.signals, self.length, padding, si=False)

    def index(self, name: str) -> int:
        """Position of signal `name` in the value tuples."""
        try:
            return self._pos[name]
        except KeyError:
            raise KeyError(f"message {self.name} has no signal {name!r}") from None

    def signal(self, name: str) -> SignalCodec:
        return self.signals[self.index(name)]

    def check_length(self, data: bytes | bytearray, source: int | None = None) -> None:
        if len(data) < self.length:
            raise DecodeError("short_frame", f"{self.name} needs {self.length} bytes, got {len(data)}",
                              pgn=self.pgn, source=source)

    def decode(self, data: bytes | bytearray, si: bool = False) -> dict[str, Any]:
        self.check_length(data)
        vals = self.values(data) if si else self.values_native(data)
        return dict(zip(self.names, vals))

    def encode(self, values: Mapping[str, Any], si: bool = False) -> bytes:
        if not self._name_set.issuperset(values):
            raise KeyError(f"message {self.name} has no signal(s) {sorted(set(values) - self._name_set)}")
        seq = [values.get(n) for n in self.names]
        return self.encode_si(seq) if si else self.encode_native(seq)

    def describe(self, data: bytes | bytearray) -> list[tuple[str, Any, str, str | None]]:
        """(name, value, unit, text) per signal for display: value in the DBC's unit or
        None; text is the value-table name of an enumerated value, or 'n/a', 'error',
        'out of range' for a missing number, else None."""
        self.check_length(data)
        out = []
        vals = self.values_native(data)
        for s, v in zip(self.signals, vals):
            raw = s.raw(data)
            text = None
            if v is None:
                text = {"not_available": "n/a", "out_of_range": "out of range"}.get(s.status(raw), "error")
            elif raw in s.choices and s.is_integer:
                text = s.choices[raw]
            out.append((s.name, v, s.unit, text))
        return out


class PgnIndex:
    """PGN -> cantools Message (and its compiled codec), ignoring priority and source."""

    def __init__(self, db: Any | None = None) -> None:
        self.db = db if db is not None else load_database()
        self._messages: dict[int, Any] = {}
        for m in self.db.messages:
            pgn = pgn_of(m.frame_id)
            if pgn in self._messages:
                raise ValueError(f"two messages with PGN {pgn}: {self._messages[pgn].name}, {m.name}")
            self._messages[pgn] = m
        self._codecs: dict[int, MessageCodec] = {}
        self._by_name = {m.name: pgn_of(m.frame_id) for m in self.db.messages}

    def __contains__(self, pgn: object) -> bool:
        return pgn in self._messages

    def __getitem__(self, pgn: int) -> Any:
        return self._messages[pgn]

    def __iter__(self) -> Iterator[int]:
        return iter(self._messages)

    def __len__(self) -> int:
        return len(self._messages)

    def get(self, pgn: int) -> Any | None:
        return self._messages.get(pgn)

    def for_id(self, can_id: int) -> Any | None:
        """The message of a received 29-bit identifier, whatever its priority and source."""
        return self._messages.get(pgn_of(can_id))

    def codec(self, pgn: int) -> MessageCodec:
        c = self._codecs.get(pgn)
        if c is None:
            c = self._codecs[pgn] = MessageCodec(self._messages[pgn])
        return c

    def codec_by_name(self, name: str) -> MessageCodec:
        return self.codec(self._by_name[name])


@functools.lru_cache(maxsize=1)
def default_index() -> PgnIndex:
    """The PgnIndex of canav's own DBC (shared, read-only)."""
    return PgnIndex()
