"""GNSS fix times on the receive clock (129029's time of fix -> GnssFix.t_meas).

The pipeline maps each 129029 time of fix onto the receive clock with a running
minimum of (receive time - time of fix) over a window: the smallest delay seen
is taken as the receiver's latency floor.
"""

from __future__ import annotations

import math
from collections import deque


class FixTimeMapper:
    """129029 time of fix -> time of validity on the receive clock.

    d = t_receive - time_of_fix (absolute UTC seconds from date and time of fix)
    is clock offset + latency. Its minimum over `window` seconds is taken as
    clock offset + `floor` (the receiver's smallest latency), so
    t_meas = t_receive - (d - min(d) + floor). An apparent latency above
    `max_latency`, or above `step` for `step_count` fixes in a row, means the
    receive clock stepped (an NTP step of the host clock, say): the estimate
    restarts. (A receiver's latency varies by tens of milliseconds, not by a
    quarter of a second for half a second on end; without the second rule, a
    forward step under `max_latency` was taken for latency until it left the
    window, and the fixes compared with the INS that far in the past.)
    """

    def __init__(self, window: float = 60.0, floor: float = 0.0, max_latency: float = 1.0,
                 step: float = 0.25, step_count: int = 5) -> None:
        self.window = window
        self.floor = floor
        self.max_latency = max_latency
        self.step = step
        self.step_count = step_count
        self._dq: deque[tuple[float, float]] = deque()   # (t_receive, d), d increasing
        self._high = 0                                    # fixes in a row with latency > step
        self.restarts = 0
        self.last: tuple[float, float] | None = None      # (t_receive, delay subtracted) of the last fix

    def reset(self) -> None:
        self._dq.clear()
        self._high = 0

    @property
    def offset(self) -> float | None:
        return self._dq[0][1] if self._dq else None

    def t_meas(self, t_rx: float, time_of_fix: float | None, date_days: int | None) -> float:
        if time_of_fix is None or not math.isfinite(time_of_fix) or not math.isfinite(t_rx):
            return t_rx
        tof = time_of_fix + (date_days * 86400.0 if date_days is not None else 0.0)
        d = t_rx - tof
        dq = self._dq
        if date_days is None and dq:
            d -= 86400.0 * round((d - dq[0][1]) / 86400.0)   # time of day only: nearest day
        while dq and dq[0][0] < t_rx - self.window:
            dq.popleft()
        if dq and d - dq[0][1] > self.max_latency:
            self.restarts += 1
            dq.clear()
        while dq and dq[-1][1] >= d:
            dq.pop()
        dq.append((t_rx, d))
        latency = d - dq[0][1] + self.floor
        if latency > self.step + self.floor:
            self._high += 1
            if self._high >= self.step_count:
                self.restarts += 1
                dq.clear()
                dq.append((t_rx, d))
                self._high = 0
                latency = self.floor
        else:
            self._high = 0
        self.last = (t_rx, latency)
        return t_rx - latency
