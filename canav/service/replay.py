"""`canav replay INPUT --config FILE --out OUTPUT.log [--realtime]`.

Reads a candump -L log (or any format python-can's LogReader reads), runs every
frame through exactly the daemon's Pipeline, and writes every frame canav would
have sent as a candump -L log. Each output frame carries the timestamp of the
input frame that caused it (or of the sensor-time tick that did: silence,
address claim). Ticks run every TICK seconds of *log* time, so the output is
deterministic: the same input gives the same output, byte for byte.
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import can

from canav.bus import j1939 as J
from canav.bus.candump import CandumpWriter
from canav.bus.logread import ReadStats, candump_frames, is_text_log, other_frames, scan_candump
from canav.progress import Progress
from canav.service.config import Config
from canav.service.pipeline import Pipeline
from canav.service.ticks import TickClock
from canav.userfiles import AtomicOutput, check_input, check_output, signals_deferred


def format_candump(msg: can.Message, channel: str = "can0") -> str:
    """A frame as one candump -L line."""
    cid = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    return f"({msg.timestamp:.6f}) {channel} {cid}#{bytes(msg.data).hex().upper()}"


@dataclass
class ReplayResult:
    frames_in: int
    frames_out: int
    log_seconds: float
    wall_seconds: float
    pipeline: Pipeline
    frames_total: int | None = None     # frames of the input (candump text), None if not counted
    interrupted: int | None = None      # the signal that stopped the replay (None: ran to the end)
    t_last: float | None = None         # timestamp of the last input frame processed
    scan: ReadStats | None = None       # the input's line check (skipped lines: a cut last line)

    @property
    def frames_per_second(self) -> float:
        return self.frames_in / self.wall_seconds if self.wall_seconds > 0 else math.inf

    @property
    def realtime_factor(self) -> float:
        return self.log_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


def read_log(path: str | Path) -> tuple[Iterator[can.Message], ReadStats | None]:
    """(frames, scan) of a log: candump text is checked line by line first
    (canav.bus.logread.LogError names the file and line of the first bad one;
    a cut last line is skipped and noted in the scan), other python-can formats
    are read as they come (scan None)."""
    check_input(path)
    if is_text_log(path):
        scan = scan_candump(path)
        return candump_frames(path, strict=True), scan
    return other_frames(path), None


def run_frames(pipeline: Pipeline, frames: Iterable[can.Message], realtime: bool = False,
               progress: Progress | None = None, done=None) -> Iterator[can.Message]:
    """Drive the pipeline with frames (and log-time ticks); yields what it sends.
    `done` (optional, .n and .t) follows the input frames whose outputs have all
    been taken by the consumer."""
    clock = TickClock()                 # ticks at k * TICK of log time, by the daemon's rule
    t0_log = t0_wall = None
    n = 0
    own = _OwnStart(pipeline)
    t_start = None
    for msg in frames:
        t = float(msg.timestamp)
        if realtime:
            if t0_log is None:
                t0_log, t0_wall = t, time.monotonic()
            delay = (t - t0_log) - (time.monotonic() - t0_wall)
            if delay > 0:
                time.sleep(min(delay, 5.0))
        if (not pipeline.started or t == t_start) and own.is_start(msg):
            # the daemon's own address claim at its start (its recording keeps it): the
            # replay starts where the daemon did, instead of at the first sensor frame
            if not pipeline.started:
                t_start = t
                yield from pipeline.start(t)
                clock.start(t)
            n += 1
            if done is not None:
                done.n, done.t = n, t
            continue
        for tick in clock.due(t):       # a gap: silence shows as it would live
            yield from pipeline.tick(tick)
        yield from pipeline.process(msg)
        n += 1
        if done is not None:
            done.n, done.t = n, t
        if progress is not None and n % 4096 == 0:
            progress.update(n)
    if clock.next_tick() is not None:
        yield from pipeline.tick(clock.next_tick())
    if progress is not None:
        progress.update(n)


class _OwnStart:
    """Recognises the frames the daemon sent when it started (the recording's first
    lines): the request for address claims from the null address and the claim
    carrying this node's NAME."""

    def __init__(self, pipeline: Pipeline) -> None:
        self.name = pipeline.claimer.name.to_bytes(8, "little")

    def is_start(self, msg: can.Message) -> bool:
        if not msg.is_extended_id:
            return False
        aid = msg.arbitration_id
        pgn, sa = J.pgn_of(aid), J.source_of(aid)
        if pgn == J.PGN_ADDRESS_CLAIMED:
            return bytes(msg.data[:8]) == self.name
        return pgn == J.PGN_REQUEST and sa == J.NULL_ADDRESS and bytes(msg.data[:3]) == \
            J.PGN_ADDRESS_CLAIMED.to_bytes(3, "little")


def replay(input_path: str | Path, config: Config, out_path: str | Path, realtime: bool = False,
           show_progress: bool | None = None, channel: str | None = None) -> ReplayResult:
    """Run a log through the pipeline into out_path (candump -L).

    The output is checked before anything is read (writable, not the input).
    Batch mode writes a temporary file renamed to out_path at the end; with
    `realtime` every frame is written and flushed as it is sent. An interruption
    (KeyboardInterrupt, or canav.userfiles.Interrupted from SIGTERM) keeps every
    frame sent so far in out_path and is reported in the result's `interrupted`."""
    check_output(out_path, [input_path])
    frames, scan = read_log(input_path)
    total = scan.frames if scan is not None else None
    pipeline = Pipeline(config)
    progress = Progress(total, enabled=show_progress)
    counter = _Counter(frames)
    n_out = 0
    interrupted = None
    wall0 = time.perf_counter()
    ch = channel or config.bus.channel
    done = _Done()
    out = open(out_path, "w", encoding="ascii", newline="\n") if realtime else AtomicOutput(out_path)
    # python-can's candump -L writer keeping every timestamp (canav.bus.candump); one
    # write() per line, so a signal never cuts a line in two
    writer = CandumpWriter(out if realtime else out.fh, channel=ch)
    try:
        try:
            for m in run_frames(pipeline, counter, realtime, progress, done):
                if realtime:
                    with signals_deferred():
                        writer.on_message_received(m)
                        out.flush()
                        n_out += 1
                    continue
                writer.on_message_received(m)
                n_out += 1
        except KeyboardInterrupt as exc:      # SIGINT, or SIGTERM as canav.userfiles.Interrupted
            interrupted = getattr(exc, "signum", signal.SIGINT)
        with signals_deferred():
            if realtime:
                out.close()
            else:
                out.commit()
    except BaseException:
        if realtime:
            out.close()     # what was sent stays: it was flushed frame by frame
        else:
            out.discard()   # a failed batch leaves the previous output (or none)
        raise
    wall = time.perf_counter() - wall0
    progress.close()
    span = (counter.t_last - counter.t_first) if counter.t_first is not None else 0.0
    n_in = done.n if interrupted is not None else counter.n
    return ReplayResult(n_in, n_out, span, wall, pipeline, frames_total=total,
                        interrupted=interrupted, t_last=done.t if interrupted is not None else counter.t_last,
                        scan=scan)


class _Done:
    """Input frames whose outputs have all been handed on, and the last one's time."""

    __slots__ = ("n", "t")

    def __init__(self) -> None:
        self.n = 0
        self.t: float | None = None


class _Counter:
    def __init__(self, it: Iterator[can.Message]) -> None:
        self.it = it
        self.n = 0
        self.t_first: float | None = None
        self.t_last: float | None = None

    def __iter__(self) -> Iterator[can.Message]:
        for m in self.it:
            self.n += 1
            if self.t_first is None:
                self.t_first = m.timestamp
            self.t_last = m.timestamp
            yield m
