"""Body rates at the solution's time from mean-rate IMU samples.

An IMU sample is the mean angular rate over (t_prev, t]; for a smoothly
varying rate it equals the rate at the interval's midpoint, so reporting it
at t lags by dt/2 (at 10 Hz in a headland turn entry, ~7 deg/s^2 * 0.05 s =
0.35 deg/s). This estimator fits a straight line through the (midpoint, mean
rate) pairs of the last `window` seconds (at least two samples) by least
squares and evaluates it at t: no lag for a linearly varying rate, and the
noise of the samples is averaged (10 Hz, 0.3 s: 1.2 sigma; 100 Hz, 0.3 s:
0.37 sigma). Running sums make each call O(1).

`MeanRate` is the plain mean rate over a fixed time (the lever-arm terms of
the measurements).
"""

from __future__ import annotations

from collections import deque

import numpy as np


class RateEstimator:
    def __init__(self, window: float = 0.3):
        self.window = float(window)
        self._d: deque = deque()
        self._t0 = None
        self._reset_sums()
        self._n_since_rebuild = 0

    def _reset_sums(self) -> None:
        self.n = 0
        self.sx = self.sxx = 0.0
        self.sy = [0.0, 0.0, 0.0]
        self.sxy = [0.0, 0.0, 0.0]

    def reset(self) -> None:
        self._d.clear()
        self._t0 = None
        self._reset_sums()

    def _add(self, x, w, sign):
        self.n += sign
        self.sx += sign * x
        self.sxx += sign * x * x
        sy, sxy = self.sy, self.sxy
        for i in range(3):
            sy[i] += sign * w[i]
            sxy[i] += sign * x * w[i]

    def update(self, t: float, dt: float, w) -> tuple[float, float, float]:
        """Add the mean rate w over (t - dt, t]; return the rate estimated at t."""
        if self._t0 is None:
            self._t0 = t
        x = (t - 0.5 * dt) - self._t0
        w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
        w = (w0, w1, w2)
        buf = self._d
        buf.append((x, w))
        # the sums, unrolled (same operations as _add)
        self.n += 1
        self.sx += x
        self.sxx += x * x
        sy, sxy = self.sy, self.sxy
        sy[0] += w0
        sy[1] += w1
        sy[2] += w2
        sxy[0] += x * w0
        sxy[1] += x * w1
        sxy[2] += x * w2
        lim = t - self._t0 - self.window
        while len(buf) > 2 and buf[0][0] < lim:
            x0, (u0, u1, u2) = buf.popleft()
            self.n -= 1
            self.sx -= x0
            self.sxx -= x0 * x0
            sy[0] -= u0
            sy[1] -= u1
            sy[2] -= u2
            sxy[0] -= x0 * u0
            sxy[1] -= x0 * u1
            sxy[2] -= x0 * u2
        self._n_since_rebuild += 1
        if self._n_since_rebuild > 2000:
            # re-reference and rebuild the sums (bounded rounding error)
            self._n_since_rebuild = 0
            shift = buf[0][0]
            items = [(xx - shift, ww) for xx, ww in buf]
            self._t0 += shift
            self._d = deque(items)
            self._reset_sums()
            for xx, ww in items:
                self._add(xx, ww, 1)
        n = self.n
        sx = self.sx
        xe = t - self._t0
        den = n * self.sxx - sx * sx
        if n < 2 or den <= 1e-12 * max(1.0, n * self.sxx):
            return w
        sy, sxy = self.sy, self.sxy
        b0 = (n * sxy[0] - sx * sy[0]) / den
        b1 = (n * sxy[1] - sx * sy[1]) / den
        b2 = (n * sxy[2] - sx * sy[2]) / den
        return ((sy[0] - b0 * sx) / n + b0 * xe,
                (sy[1] - b1 * sx) / n + b1 * xe,
                (sy[2] - b2 * sx) / n + b2 * xe)


class MeanRate:
    """Mean corrected body rate over the last `window` seconds.

    The rate in the lever-arm terms of measurements is this mean over a fixed
    time, so its noise does not grow with the IMU rate (one sample at 10 Hz,
    ten at 100 Hz). Samples (t, dt, w) cover t - dt .. t.
    """

    def __init__(self, window: float):
        self.window = window
        self._buf: deque = deque()

    def clear(self) -> None:
        self._buf.clear()

    def add(self, t: float, dt: float, w) -> None:
        buf = self._buf
        buf.append((t, dt, w))
        while buf and buf[0][0] - buf[0][1] < t - self.window - 1e-6:
            buf.popleft()

    def mean(self, last) -> np.ndarray:
        """The time-weighted mean; `last` (the last sample's rate) when the
        window holds one sample or none."""
        buf = self._buf
        if len(buf) <= 1:
            return np.array(last, dtype=float)
        s0 = s1 = s2 = tot = 0.0
        for _, dt, w in buf:
            s0 += dt * w[0]
            s1 += dt * w[1]
            s2 += dt * w[2]
            tot += dt
        if tot <= 0.0:
            return np.array(last, dtype=float)
        return np.array([s0 / tot, s1 / tot, s2 / tot])
