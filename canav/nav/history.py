"""A short buffer of past INS states for GNSS latency compensation.

A fix measured at t_meas but delivered later is compared with the INS state
*at t_meas* (interpolated from this buffer): the innovation is formed in the
past, the correction is applied to the current state. The error state is
assumed constant over the latency (it changes on the time scale of the sensor
errors, tens of seconds; the latency is tens of milliseconds), which is the
usual "delayed measurement, current-state correction" scheme.

Closed-loop corrections made after a state was stored apply to it too (the
error is the same): the buffer keeps running totals of the corrections and
each entry remembers the totals at the time it was stored, so that a lookup
adds the corrections made since, without rewriting the buffer.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque

from canav.nav.attitude import quat_multiply as _qmul, quat_normalise as _qnorm
from canav.nav.strapdown import SNAP_Q


class StateHistory:
    """Time-ordered INS states (lat, lon, h, vn, ve, vd, q0, q1, q2, q3) of the last `length` seconds."""

    def __init__(self, length: float = 1.5):
        self.length = float(length)
        self._t: deque[float] = deque()
        self._s: deque[tuple] = deque()
        self._c: deque[tuple] = deque()
        self._tot_lin = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # lat, lon, h, vn, ve, vd corrections
        self._tot_q = (1.0, 0.0, 0.0, 0.0)                # product of attitude corrections

    def __len__(self) -> int:
        return len(self._t)

    def clear(self) -> None:
        self._t.clear()
        self._s.clear()
        self._c.clear()

    @property
    def span(self) -> tuple[float, float]:
        if not self._t:
            return math.nan, math.nan
        return self._t[0], self._t[-1]

    def append(self, t: float, snap: tuple) -> None:
        """snap = (lat, lon, h, vn, ve, vd, q0, q1, q2, q3) after the step ending at t."""
        if self._t and t <= self._t[-1]:
            self.clear()  # the clock went back: the old history is meaningless
        self._t.append(t)
        self._s.append(snap)
        self._c.append((self._tot_lin, self._tot_q))
        lim = t - self.length
        while len(self._t) > 2 and self._t[0] < lim:
            self._t.popleft()
            self._s.popleft()
            self._c.popleft()

    def correct(self, dlin: tuple, dq: tuple) -> None:
        """Record a closed-loop correction: state += dlin (lat, lon, h, vn, ve, vd)
        and q <- dq * q."""
        a, b = self._tot_lin, dlin     # (a 6-tuple: the generator over zip() costs ~1 us more)
        self._tot_lin = (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5])
        self._tot_q = _qnorm(_qmul(dq, self._tot_q))

    def _corrected(self, i: int) -> tuple:
        s = self._s[i]
        lin0, q0 = self._c[i]
        tl = self._tot_lin
        lin = (s[0] + tl[0] - lin0[0], s[1] + tl[1] - lin0[1], s[2] + tl[2] - lin0[2],
               s[3] + tl[3] - lin0[3], s[4] + tl[4] - lin0[4], s[5] + tl[5] - lin0[5])
        if q0 == self._tot_q:
            q = s[SNAP_Q]
        else:
            inv = (q0[0], -q0[1], -q0[2], -q0[3])
            q = _qnorm(_qmul(_qmul(self._tot_q, inv), s[SNAP_Q]))
        return lin + tuple(q)

    def at(self, t: float) -> tuple | None:
        """State at time t by linear interpolation (quaternion: normalised lerp),
        with the corrections made since; None when t lies outside the buffer."""
        ts = self._t
        if not ts or t < ts[0] - 1e-9 or t > ts[-1] + 1e-9:
            return None
        i = bisect_left(ts, t - 1e-9)
        if i >= len(ts):
            i = len(ts) - 1
        if abs(ts[i] - t) <= 1e-9 or i == 0:
            return self._corrected(i)
        t0, t1 = ts[i - 1], ts[i]
        a = (t - t0) / (t1 - t0)
        s0, s1 = self._corrected(i - 1), self._corrected(i)
        out = (s0[0] + a * (s1[0] - s0[0]), s0[1] + a * (s1[1] - s0[1]), s0[2] + a * (s1[2] - s0[2]),
               s0[3] + a * (s1[3] - s0[3]), s0[4] + a * (s1[4] - s0[4]), s0[5] + a * (s1[5] - s0[5]))
        w0, x0, y0, z0 = s0[SNAP_Q]
        w1, x1, y1, z1 = s1[SNAP_Q]
        sign = 1.0 if w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1 >= 0 else -1.0
        q = _qnorm((w0 + a * (sign * w1 - w0), x0 + a * (sign * x1 - x0),
                    y0 + a * (sign * y1 - y0), z0 + a * (sign * z1 - z0)))
        return out + q
