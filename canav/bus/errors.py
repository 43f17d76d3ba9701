"""The CAN layer's one error type."""

from __future__ import annotations


class DecodeError(Exception):
    """A received frame that cannot be decoded.

    kind    what was wrong, one of KINDS
    pgn     the frame's PGN when known
    source  the frame's source address when known
    """

    KINDS = (
        "unknown_pgn",   # not a PGN the decoder takes as input (only raised in strict mode)
        "short_frame",   # fewer data bytes than the layout needs
        "out_of_range",  # a value outside its field's valid range that is not a n/a/error code
        "bad_source",    # a source address that may not send this PGN
        "bad_frame",     # not a 29-bit data frame (standard id, remote or error frame)
        "fast_packet",   # an inconsistent NMEA 2000 fast-packet frame
        "transport",     # an inconsistent ISO 11783-3 transport-protocol frame
    )

    def __init__(self, kind: str, message: str = "", pgn: int | None = None,
                 source: int | None = None) -> None:
        if kind not in self.KINDS:
            raise ValueError(f"unknown DecodeError kind {kind!r}")
        self.kind = kind
        self.pgn = pgn
        self.source = source
        where = []
        if pgn is not None:
            where.append(f"PGN {pgn}")
        if source is not None:
            where.append(f"source 0x{source:02X}")
        text = f"{kind}: {message}" if message else kind
        if where:
            text += f" ({', '.join(where)})"
        super().__init__(text)
