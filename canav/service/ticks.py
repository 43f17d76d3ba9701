"""The pipeline's ticks on the receive clock, one rule for the daemon and `canav replay`.

Ticks (silence, half epochs, address claim timers) run at k * TICK of the
receive clock. A tick runs after every frame stamped before it and before
every frame stamped at or after it. `canav replay` applies the rule to the
log; the daemon applies it to every frame it reads (the ticks a frame's
timestamp has passed run before the frame) and, between frames, to the wall
clock once the socket is drained. So a frame that a busy loop reads late is
still processed before the ticks it precedes, and a recording replays to
the frames sent live.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from canav.service.pipeline import TICK

MAX_GAP_TICKS = 1200     # ticks run through a gap of the clock (60 s); beyond it time resumes
BACK_JUMP = 1.0          # s: a time this far before the next tick is the clock going back


class TickClock:
    """Which ticks are due before a frame (or a moment) at time t."""

    __slots__ = ("next_k",)

    def __init__(self) -> None:
        self.next_k: int | None = None      # index of the next tick to run

    def start(self, t: float) -> None:
        """The pipeline started at t: the first tick is the next one after t."""
        self.next_k = math.floor(t / TICK) + 1

    def due(self, t: float) -> Sequence[float]:
        """The times of the ticks to run before a frame stamped t (every tick at
        or before t not run yet, at most MAX_GAP_TICKS of them), in a list; none
        due is an empty tuple (called for every frame: nothing allocated). The first
        time seen, and a time BACK_JUMP or more before the next tick (the clock went
        back), restart the ticks after t; after a gap longer than MAX_GAP_TICKS
        they resume after t."""
        k = self.next_k
        if k is not None and t < k * TICK:
            if t >= k * TICK - BACK_JUMP:
                return ()                   # before the next tick: most frames
            k = None
        if k is None:
            self.next_k = math.floor(t / TICK) + 1
            return ()
        out = []
        while k * TICK <= t and len(out) < MAX_GAP_TICKS:
            out.append(k * TICK)
            k += 1
        if k * TICK <= t:
            k = math.floor(t / TICK) + 1
        self.next_k = k
        return out

    def next_tick(self) -> float | None:
        """The time of the next tick (None before the first time)."""
        return None if self.next_k is None else self.next_k * TICK
