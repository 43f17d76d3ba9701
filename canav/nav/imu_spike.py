"""Implausible IMU samples: single-sample spikes, and a sensor that keeps making them.

A sample is a spike on one half (gyro or accelerometer) when one of its axes
jumps from the last accepted value by more than

    k * spread + J * dt

spread the recent spread of the accepted one-step differences of that axis:
       the second largest |difference| over the last `window` samples
       (vibration and manoeuvres widen it, a rejected spike does not enter it,
       one spike too small to be found moves it only to the third largest;
       a high order statistic, not the median: engine harmonics aliased near
       zero frequency make vibration bursty, a median of its quiet part is far
       below its bursts), floored by the sensor's resolution;
J dt   the largest change a vehicle can make in the sample interval (angular
       acceleration for the gyro, jerk for the accelerometer).

A sample that is far from the reference but agrees with the rejected one before
it is a level change the vehicle really made (a hit, the start of a turn the
spread had not seen): it is accepted and becomes the reference, as is any
sample after `max_run` rejections in a row. The navigator bridges a spike like
a missing half (the last good value held, its covariance grown).

A sensor with `fault_count` spikes or more in the last `fault_window` seconds
is faulty (NavFlag.IMU_FAULT). Derivation and figures:
docs/derivations/innovation-monitor.md, section 2. Pure numerics.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from canav.nav.validate import require

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class SpikeConfig:
    k: float = 4.0                       # times the spread, beyond the vehicle's own change
    window: int = 64                     # accepted differences the spread is taken over
    min_window: int = 12                 # no test before this many
    gyro_jump: float = 150.0 * _DEG      # rad/s^2, the largest angular acceleration of the vehicle
    accel_jump: float = 30.0             # m/s^3, the largest jerk of its specific force
    gyro_floor: float = 0.05 * _DEG      # rad/s, the spread's floor (ARI resolution 1/128 deg/s)
    accel_floor: float = 0.02            # m/s^2 (ACCS resolution 0.01 m/s^2)
    max_run: int = 3                     # rejections in a row before the value is taken
    fault_window: float = 60.0           # s
    fault_count: int = 3                 # spikes in fault_window -> faulty

    def __post_init__(self) -> None:
        require(self, positive=("k", "gyro_jump", "accel_jump", "gyro_floor", "accel_floor", "fault_window"),
                at_least_one=("window", "min_window", "max_run", "fault_count"))
        if self.window < 2 or self.min_window > self.window:
            raise ValueError(f"window: expected 2 <= min_window <= window, got {self.min_window!r} and "
                             f"{self.window!r}")


class _Axes:
    """Reference, spread and last rejected value of one sensor half (3 axes).
    Written out per axis: it runs on every IMU sample."""

    __slots__ = ("jump", "floor", "k", "min_window", "max_run", "ref", "d0", "d1", "d2", "lim", "ready",
                 "rejected", "run", "n_since")

    # the spread is recomputed every this many accepted samples (it follows the
    # vibration's level, which changes over seconds, not samples)
    EVERY = 8

    def __init__(self, jump: float, floor: float, cfg: SpikeConfig) -> None:
        self.jump, self.floor = jump, floor
        self.k, self.min_window, self.max_run = cfg.k, cfg.min_window, cfg.max_run
        self.d0 = deque(maxlen=cfg.window)
        self.d1 = deque(maxlen=cfg.window)
        self.d2 = deque(maxlen=cfg.window)
        self.reset()

    def reset(self) -> None:
        self.ref = None
        self.d0.clear()
        self.d1.clear()
        self.d2.clear()
        self.lim = (math.inf, math.inf, math.inf)   # k * spread per axis
        self.ready = False
        self.rejected = None
        self.run = 0
        self.n_since = 0

    def _spread(self) -> None:
        # the second largest difference: sorted() in C is ~3x faster than
        # heapq.nlargest(2, d)[1] on 64 values, and the same value (finite floats)
        k, fl = self.k, self.floor
        self.lim = (k * max(sorted(self.d0)[-2], fl), k * max(sorted(self.d1)[-2], fl),
                    k * max(sorted(self.d2)[-2], fl))
        self.ready = True

    def test(self, v, dt: float) -> bool:
        """True when v (3 values) is a spike; otherwise v becomes the reference."""
        ref = self.ref
        if ref is None:
            self.ref = v
            return False
        x0, x1, x2 = v
        r0, r1, r2 = ref
        e0, e1, e2 = abs(x0 - r0), abs(x1 - r1), abs(x2 - r2)
        if self.ready:
            lj = self.jump * dt
            l0, l1, l2 = self.lim
            if e0 > l0 + lj or e1 > l1 + lj or e2 > l2 + lj:
                rj = self.rejected
                if self.run < self.max_run and (rj is None or abs(x0 - rj[0]) > l0 + lj
                                                or abs(x1 - rj[1]) > l1 + lj or abs(x2 - rj[2]) > l2 + lj):
                    self.rejected = v
                    self.run += 1
                    return True
                # a level change (it agrees with the rejected sample before it) or a stale reference: take it
        self.d0.append(e0)
        self.d1.append(e1)
        self.d2.append(e2)
        self.ref = v
        self.rejected = None
        self.run = 0
        n = self.n_since + 1
        if n >= self.EVERY or (not self.ready and len(self.d0) >= self.min_window):
            n = 0
            if len(self.d0) >= self.min_window:
                self._spread()
        self.n_since = n
        return False


class SpikeDetector:
    """Feed every IMU sample with `check`; it says which half is a spike.

    stats: spikes (gyro halves + accelerometer halves), samples checked.
    `faulty` is True while the spike rate is above the configured limit."""

    def __init__(self, cfg: SpikeConfig | None = None) -> None:
        self.cfg = c = cfg or SpikeConfig()
        self._g = _Axes(c.gyro_jump, c.gyro_floor, c)
        self._a = _Axes(c.accel_jump, c.accel_floor, c)
        self._times: deque = deque()
        self.spikes = 0
        self.checked = 0

    def reset(self) -> None:
        """Forget the references (after a gap or a restart); the fault history stays."""
        self._g.reset()
        self._a.reset()

    def check(self, t: float, dt: float, gyro, accel, gyro_ok: bool = True,
              accel_ok: bool = True) -> tuple[bool, bool]:
        """(gyro half is a spike, accelerometer half is a spike) of the sample at
        t, dt after the previous one. Halves that are not ok (missing, flagged
        in error) are not tested and do not move the references."""
        self.checked += 1
        sg = self._g.test(gyro, dt) if gyro_ok else False
        sa = self._a.test(accel, dt) if accel_ok else False
        if sg or sa:
            self.spikes += 1
            self._times.append(t)
        return sg, sa

    def faulty(self, t: float) -> bool:
        """fault_count spikes or more in the fault_window seconds up to t."""
        q = self._times
        if not q:
            return False
        while q and (q[0] < t - self.cfg.fault_window or q[0] > t + 1.0):
            q.popleft()
        return len(q) >= self.cfg.fault_count
