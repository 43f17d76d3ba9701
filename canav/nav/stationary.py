"""Vehicle at rest from windowed IMU statistics (the stationary detector).

Used by the alignment (levelling and gyro bias at rest, canav.nav.alignment)
and by the navigator (ZUPT / ZARU). Its settings are the detector part of
canav.nav.alignment.AlignmentConfig.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from canav.samples import ImuFlag, ImuSample

G_STANDARD = 9.80665  # m/s^2, the default gravity of the detector's magnitude test

_BAD_IMU_INT = int(ImuFlag.GYRO_ERROR | ImuFlag.ACCEL_ERROR | ImuFlag.GYRO_MISSING | ImuFlag.ACCEL_MISSING
                   | ImuFlag.SATURATED | ImuFlag.STUCK)
_isfinite = math.isfinite


def sample_ok(s: ImuSample) -> bool:
    """The sample has no error flag and finite values."""
    if int(s.flags) & _BAD_IMU_INT:
        return False
    g, a = s.gyro, s.accel
    try:
        if len(g) == 3 and len(a) == 3:
            return (_isfinite(g[0]) and _isfinite(g[1]) and _isfinite(g[2])
                    and _isfinite(a[0]) and _isfinite(a[1]) and _isfinite(a[2]))
    except TypeError:
        pass
    return bool(np.all(np.isfinite(g)) and np.all(np.isfinite(a)))


class StationaryDetector:
    """Vehicle at rest from windowed IMU statistics.

    Stationary when, over the last `cfg.window` seconds (at least
    `cfg.min_window_samples` samples): every accelerometer axis has std
    <= accel_std_max, | |mean f| - g | <= accel_mag_tol, every gyro axis has
    std <= gyro_std_max and |mean w| <= gyro_mag_max, and no recent external
    speed hint exceeds its threshold (speed_hint). Bad samples (NaN, error flags) and time
    gaps restart the window.

    The two std thresholds are floors: once the IMU's own noise at rest is known
    (measured while GNSS says the vehicle stands, engine running:
    canav.nav.measured_noise), `follow_noise` raises them to `noise_factor` times
    the measured per-sample std per sensor (the largest axis), so that an idling,
    vibrating IMU is still found at rest; the vibration grows with the engine's
    load, so driving still exceeds them (docs/derivations/noise-latency-mount.md,
    "Stationary detector on a vibrating IMU").

    While at rest the window's mean must also stay where it was one window after the
    rest began (the first window still holds the stop itself),
    per axis within max(drift_*, drift_sigmas sqrt(2) sigma_mean), sigma_mean the
    noise of a window mean (the measured low-frequency density / sqrt(window) once
    follow_noise has it, else std_max / sqrt(n), the most a window at rest may have;
    sqrt(2): the reference is such a mean too):
    a smooth pull-away changes the mean specific force long before it changes the
    window's std or the magnitude of its mean (1.5 m/s^2 forward changes |f| by
    0.11 m/s^2 only), which matters most once the std thresholds follow a vibration.
    """

    noise_factor = 1.5          # threshold / measured std at rest (the window's std fluctuates by ~10 %)
    drift_accel = 0.05          # m/s^2, least allowed change of the window's mean specific force at rest
    drift_gyro = math.radians(0.1)   # rad/s, the same for the mean rate
    drift_sigmas = 4.0

    def __init__(self, cfg=None):
        if cfg is None:
            from canav.nav.alignment import AlignmentConfig
            cfg = AlignmentConfig()
        self.cfg = cfg
        self._buf: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._vals: deque[tuple] = deque()   # the window's six components as floats (gyro, accel)
        self._t_last: float | None = None
        self._hint: tuple[float, float] | None = None
        self.stationary = False
        self.gyro_std_max = float(cfg.gyro_std_max)     # thresholds in use (>= cfg's, follow_noise)
        self.accel_std_max = float(cfg.accel_std_max)
        self._rest_mean: list | None = None              # the window's mean when the rest began
        self._rest_t0 = -math.inf                        # when the rest began (the reference settles for a window)
        self._mean_density: tuple | None = None          # (gyro, accel) low-frequency density at rest
        self._clear_sums()

    def follow_noise(self, gyro_std, accel_std, gyro_density=None, accel_density=None) -> None:
        """Thresholds from the per-axis std measured at rest (vibration included):
        noise_factor x the largest axis, never below the configured values; the
        densities [unit/sqrt(Hz)] of the part that does not average out (block means,
        canav.nav.noise_estimate) give the noise of the window's mean. Non-finite
        input leaves them unchanged."""
        g = max((float(x) for x in gyro_std), default=math.nan)
        a = max((float(x) for x in accel_std), default=math.nan)
        if math.isfinite(g) and math.isfinite(a):
            self.gyro_std_max = max(float(self.cfg.gyro_std_max), self.noise_factor * g)
            self.accel_std_max = max(float(self.cfg.accel_std_max), self.noise_factor * a)
        if gyro_density is not None and accel_density is not None:
            gd = max(float(x) for x in gyro_density)
            ad = max(float(x) for x in accel_density)
            if math.isfinite(gd) and math.isfinite(ad):
                self._mean_density = (gd, ad)

    def _clear_sums(self) -> None:
        # running sums of (x - k) and (x - k)^2 per component about a reference k
        # near the data (no cancellation in the variance); rebuilt now and then
        self._k = None
        self._s1 = [0.0] * 6
        self._s2 = [0.0] * 6
        self._n_since_rebuild = 0

    def _rebuild_sums(self) -> None:
        vals = self._vals
        k = vals[-1] if vals else None
        s1 = [0.0] * 6
        s2 = [0.0] * 6
        for v in vals:
            for i in range(6):
                d = v[i] - k[i]
                s1[i] += d
                s2[i] += d * d
        self._k, self._s1, self._s2 = k, s1, s2
        self._n_since_rebuild = 0

    def reset(self) -> None:
        self._buf.clear()
        self._vals.clear()
        self._clear_sums()
        self._t_last = None
        self.stationary = False
        self._rest_mean = None

    def set_gravity(self, g: float) -> None:
        self.cfg.gravity = float(g)

    def speed_hint(self, t: float, speed: float, speed_std: float = 0.0) -> None:
        """An external speed (GNSS, wheel) at time t and its 1-sigma; a speed
        above max(speed_hint_max, speed_hint_nsigma * speed_std) vetoes rest."""
        sp, sd = abs(float(speed)), float(speed_std)
        if not (math.isfinite(sp) and math.isfinite(sd)):
            return
        self._hint = (float(t), sp, max(self.cfg.speed_hint_max, self.cfg.speed_hint_nsigma * sd))
        if sp <= self._hint[2] and not self.stationary:
            self._rest_mean = None        # at rest by the external speed: the next window's mean is the reference

    @property
    def window_samples(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        return list(self._buf)

    def update(self, s: ImuSample) -> bool:
        cfg = self.cfg
        if not sample_ok(s):
            self.reset()
            return False
        if self._t_last is not None and (s.t <= self._t_last or s.t - self._t_last > cfg.max_gap):
            self.reset()
        self._t_last = s.t
        g = np.asarray(s.gyro, dtype=float)
        a = np.asarray(s.accel, dtype=float)
        self._buf.append((s.t, g, a))
        v = (float(g[0]), float(g[1]), float(g[2]), float(a[0]), float(a[1]), float(a[2]))
        self._vals.append(v)
        k = self._k
        if k is None:
            self._k = k = v
        s1, s2 = self._s1, self._s2
        for i in range(6):
            d = v[i] - k[i]
            s1[i] += d
            s2[i] += d * d
        buf, vals = self._buf, self._vals
        while buf and s.t - buf[0][0] > cfg.window:
            buf.popleft()
            old = vals.popleft()
            for i in range(6):
                d = old[i] - k[i]
                s1[i] -= d
                s2[i] -= d * d
        self._n_since_rebuild += 1
        if self._n_since_rebuild >= 1000 or not buf:
            self._rebuild_sums()   # bounded rounding of the running sums, and a reference near the data
        self.stationary = self._test(s.t)
        return self.stationary

    def _test(self, t: float) -> bool:
        cfg = self.cfg
        n = len(self._buf)
        if n < max(2, cfg.min_window_samples):
            return False
        # the window must span (almost) its full length to decide
        if t - self._buf[0][0] < 0.8 * cfg.window:
            return False
        if self._hint is not None and t - self._hint[0] <= cfg.speed_hint_timeout \
                and self._hint[1] > self._hint[2]:
            self._rest_mean = None
            return False
        # population (ddof 0) std and mean of each component over the window
        s1, s2, k = self._s1, self._s2, self._k
        std = [math.sqrt(max((s2[i] - s1[i] * s1[i] / n) / n, 0.0)) for i in range(6)]
        mean = [k[i] + s1[i] / n for i in range(6)]
        if not self._window_at_rest(std, mean):
            self._rest_mean = None        # moving by the window's own statistics: a new rest starts afresh
            return False
        ref = self._rest_mean
        if ref is None or t - self._rest_t0 < cfg.window:
            # the reference settles over the rest's first window: that window still holds
            # the samples of the stop itself (the end of the braking), whose mean is not
            # the one at rest
            if ref is None:
                self._rest_t0 = t
            self._rest_mean = mean
            return True
        # the mean has moved since the rest began: motion. The reference is kept, so the
        # detector does not re-enter rest on the moving mean; it is dropped by a reset
        # (the navigator's speed rising above zupt_max_speed), by the window's statistics
        # saying motion, or by a speed hint saying rest (speed_hint)
        ks = self.drift_sigmas * math.sqrt(2.0)
        md = self._mean_density
        if md is None:      # the most noise a window at rest may have (it passed the std test)
            sm_g, sm_a = self.gyro_std_max / math.sqrt(n), self.accel_std_max / math.sqrt(n)
        else:
            span = max(t - self._buf[0][0], 1e-6)
            sm_g, sm_a = md[0] / math.sqrt(span), md[1] / math.sqrt(span)
        # one tolerance per sensor (the same for its three axes)
        tol_g = max(self.drift_gyro, ks * sm_g)
        tol_a = max(self.drift_accel, ks * sm_a)
        for i in range(6):
            if abs(mean[i] - ref[i]) > (tol_g if i < 3 else tol_a):
                return False
        return True

    def _window_at_rest(self, std, mean) -> bool:
        cfg = self.cfg
        if max(std[3], std[4], std[5]) > self.accel_std_max:
            return False
        if abs(math.sqrt(mean[3] * mean[3] + mean[4] * mean[4] + mean[5] * mean[5]) - cfg.gravity) \
                > cfg.accel_mag_tol:
            return False
        if max(std[0], std[1], std[2]) > self.gyro_std_max:
            return False
        return math.sqrt(mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]) <= cfg.gyro_mag_max
