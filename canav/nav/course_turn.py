"""The turn rate of the vehicle's velocity, from the GNSS alone.

The latency's signature in a fix, -v_ant dtau, is an along-track offset that
turns with the antenna's velocity; the latency is observable while that
velocity turns, and only then (docs/derivations/noise-latency-mount.md, "A turn
is a turn of the velocity"). `CourseTurn` keeps the 12-state GNSS filter's
horizontal velocity after each fix it took and reads how fast its direction
turned over a window. The 12-state filter follows the fixes alone: engine
vibration aliased into the gyros, which swings the INS heading by degrees within
a second on a straight, does not reach it. Its course is only as good as the
speed allows (1 cm/s of velocity noise is 0.6 deg at 1 m/s), so it is read from
`min_speed` on. Pure numerics.
"""

from __future__ import annotations

import math
from collections import deque


class CourseTurn:
    """The course of the GNSS velocity over time, and its turn rate.

    Parameters
    ----------
    window : s, the rate is the course change over at least this time.
    min_speed : m/s, below this at either end the course is not read (None).
    keep : s, entries older than window + keep before the newest are dropped.
    """

    __slots__ = ("window", "min_speed", "keep", "_q")

    def __init__(self, window: float = 1.0, min_speed: float = 1.5, keep: float = 2.0) -> None:
        self.window = float(window)
        self.min_speed = float(min_speed)
        self.keep = float(keep)
        self._q: deque = deque()

    def __len__(self) -> int:
        return len(self._q)

    def add(self, t: float, v_north: float, v_east: float) -> None:
        """The GNSS velocity [m/s] at fix time t (increasing; an older t is ignored)."""
        q = self._q
        if not (math.isfinite(t) and math.isfinite(v_north) and math.isfinite(v_east)):
            return
        if q and t <= q[-1][0]:
            return
        q.append((float(t), float(v_north), float(v_east)))
        while q[0][0] < t - self.window - self.keep:
            q.popleft()

    def shift_time(self, dt: float) -> None:
        """The time references moved by dt (the receive clock was re-based)."""
        self._q = deque((t + dt, vn, ve) for t, vn, ve in self._q)

    def rate(self, t: float) -> float | None:
        """The course's rate of turn [rad/s, positive clockwise seen from above,
        as the yaw] between the latest entry at or before t and the latest one at
        least `window` before it; a course change beyond 90 degrees is read as a
        reversal (folded to [-90, 90] deg). None (no course to read) when there is
        no such pair within 2 windows, the latest entry is more than a window
        before t (a GNSS gap), or the speed at either end is below min_speed."""
        q = self._q
        eps = 1e-6
        i1 = len(q) - 1
        while i1 >= 0 and q[i1][0] > t + eps:
            i1 -= 1
        if i1 < 1:
            return None
        t1, n1, e1 = q[i1]
        if t - t1 > self.window:
            return None
        i0 = i1 - 1
        while i0 >= 0 and q[i0][0] > t1 - self.window + eps:
            i0 -= 1
        if i0 < 0:
            return None
        t0, n0, e0 = q[i0]
        if t1 - t0 > 2.0 * self.window:
            return None
        if math.hypot(n0, e0) < self.min_speed or math.hypot(n1, e1) < self.min_speed:
            return None
        # the angle from v0 to v1 about the down axis (N x E = D: a right turn is positive)
        d = math.atan2(n0 * e1 - e0 * n1, n0 * n1 + e0 * e1)
        return math.remainder(d, math.pi) / (t1 - t0)
