"""candump -L logs written with python-can: `CandumpWriter` (one file) and
`RotatingCandump` (a recording rotated by size).

Both are python-can's own writers (`can.CanutilsLogWriter`, `can.SizedRotatingLogger`,
which `can.CanutilsLogReader` and can-utils' canplayer read back), with two
changes a recording needs:

* Every frame keeps its own timestamp, to the microsecond, as the pipeline
  computed with it. CanutilsLogWriter replaces a timestamp smaller than the
  previous one by the previous one; a receive clock that steps back (an NTP step)
  would then be hidden in the recording, and a replay would compute other
  outputs than the live run did.
* Rotation keeps `backups` files, `NAME.1` the newest (SizedRotatingLogger's own
  names carry a date and a counter and are never deleted: a full disk on the
  tractor). A recording is appended to, never truncated, when it already exists.

Lines are `(seconds.microseconds) channel ID#DATA` plus python-can's direction
flag: ` R` for received frames, ` T` for frames canav sent (`Message.is_rx`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TextIO

import can


def recorded_time(t: float) -> float:
    """The timestamp `t` as a candump -L log keeps it (microseconds) and its reader gives it
    back: float(f"{t:.6f}"). A pipeline that computes with recorded_time(msg.timestamp)
    computes with exactly the times its recording replays (a double near 1.7e9 s has a
    resolution of 0.24 us: a kernel timestamp seconds + microseconds * 1e-6 can differ
    from the parsed text by that much)."""
    return float(f"{t:.6f}")


class CandumpWriter(can.CanutilsLogWriter):
    """python-can's candump -L writer; every frame keeps its own timestamp.

    file     path or text file object; `append` keeps what the file holds
    channel  written for frames without a channel of their own
    """

    def __init__(self, file: str | os.PathLike | TextIO, channel: str = "can0", append: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(file, channel=channel, append=append, **kwargs)

    def on_message_received(self, msg: can.Message) -> None:
        t = msg.timestamp
        if t is None or msg.is_error_frame or msg.is_remote_frame or msg.is_fd or not msg.is_extended_id:
            if t is not None:
                # the parent's floor follows every frame, so no timestamp is changed
                self.last_timestamp = t
            super().on_message_received(msg)
            return
        # a 29-bit classic data frame (all canav sends): the parent's line for it,
        # written here in a third of the parent's time
        self.last_timestamp = t
        channel = msg.channel if msg.channel is not None else self.channel
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            channel = f"can{channel}"
        self.file.write(f"({t:f}) {channel} {msg.arbitration_id:08X}#{msg.data.hex().upper()}"
                        f"{' R' if msg.is_rx else ' T'}\n")


# more than the bytes of a line without its data: "(" timestamp (< 1e15 s: 22) ") "
# channel (< 32) " " identifier (8) "#" " R" newline; the data adds 2 per byte
_LINE_BOUND = 72


class RotatingCandump(can.SizedRotatingLogger):
    """A candump -L recording rotated at `max_bytes`: PATH, PATH.1 (newest) .. PATH.<backups>.

    An existing PATH is appended to. `backups=0` keeps no old file (PATH starts again).
    The writer is always CandumpWriter, whatever the file name's suffix.
    """

    def __init__(self, path: str | os.PathLike, max_bytes: int, backups: int, channel: str = "can0") -> None:
        path = Path(path)
        if max_bytes <= 0 or backups < 0:
            raise ValueError("max_bytes must be > 0 and backups >= 0")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.backups = backups
        self._first = True
        self._estimate = 0
        super().__init__(str(path), max_bytes=max_bytes, channel=channel)
        self.namer = lambda default: f"{self.base_filename}.1"
        self.rotator = self._shift

    def should_rollover(self, msg: can.Message) -> bool:
        # a text file's tell() costs ~3 us, more than writing the line: the size is
        # estimated from an upper bound of each line's length and asked of the file
        # only when the estimate reaches max_bytes, so the rotation happens at the
        # first frame at or over max_bytes, as with SizedRotatingLogger's check
        self._estimate += _LINE_BOUND + 2 * len(msg.data)
        if self._estimate < self.max_bytes:
            return False
        size = self.writer.file_size()
        self._estimate = size if size is not None else 0
        return size is not None and size >= self.max_bytes

    def _get_new_writer(self, filename: str | os.PathLike) -> CandumpWriter:
        # the first file of a run continues an existing recording; after a rollover a new one
        append, self._first = self._first, False
        w = CandumpWriter(filename, append=append, **self.writer_kwargs)
        self._estimate = w.file_size() or 0
        return w

    def _shift(self, source: str | os.PathLike, dest: str | os.PathLike) -> None:
        base = Path(self.base_filename)
        if self.backups == 0:
            base.unlink(missing_ok=True)
            return
        base.with_name(f"{base.name}.{self.backups}").unlink(missing_ok=True)
        for i in range(self.backups - 1, 0, -1):
            src = base.with_name(f"{base.name}.{i}")
            if src.exists():
                src.replace(base.with_name(f"{base.name}.{i + 1}"))
        if Path(source).exists():
            Path(source).replace(dest)

    def write(self, msg: can.Message) -> None:
        """Record one frame (as on_message_received)."""
        self.on_message_received(msg)

    @property
    def path(self) -> Path:
        return Path(self.base_filename)

    def flush(self) -> None:
        self.writer.file.flush()

    def close(self) -> None:
        self.stop()
