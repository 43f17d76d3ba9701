"""IMU noise from the data: stationary noise, Allan deviation, mount roll calibration.

Pure numerics (no I/O). Used online by the navigator (the noise measured while the
vehicle stands during the alignment, engine running, becomes the process noise
when it exceeds the configured floor) and offline by `canav calibrate`.
The derivations are in docs/derivations/noise-latency-mount.md.

Units: rad/s, m/s^2, s. A white sequence of per-sample standard deviation sigma
sampled every dt (each sample the mean over its interval, as an integrating MEMS
sensor reports) has the one-sided density N = sigma sqrt(dt) [unit/sqrt(Hz)].
Vibration is not white: engine harmonics (aliased by the sampling) put most of
their power far above the filter's bandwidth, where it integrates to a bounded
angle (2 deg/s RMS at 27 Hz is a 0.02 deg wobble), not to a random walk. What the
error-state filter's G Q G^T must carry is the density of the noise that does
integrate: the variance of block means over T, times T (for white noise the
same N at every T; a tone above 1/T averages out; an engine harmonic aliased to
near 0 Hz does not, and is counted). `StationaryNoiseMeter` takes the largest
over T = 0.5 s and 1 s (the noise below ~1 Hz, which the filter integrates as a
random walk; 0.1 s blocks also count tones of 1-5 Hz, which integrate to a bounded
wobble, and overstated the low-frequency density of the simulated idling engine by
10-40 %), or T = 0.1 s on a stand too short for twenty 0.5 s blocks; the per-sample
std (vibration included) is reported beside it. `block_density` itself defaults to
0.1 and 0.5 s (`canav calibrate`'s figure).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from canav.nav import attitude


# ---------------------------------------------------------------------------- online

class RunningMoments:
    """Welford mean and variance per axis (3 axes)."""

    __slots__ = ("n", "mean", "m2", "dt_sum")

    def __init__(self) -> None:
        self.n = 0
        self.mean = [0.0, 0.0, 0.0]
        self.m2 = [0.0, 0.0, 0.0]
        self.dt_sum = 0.0

    def add(self, x, dt: float) -> None:
        self.n += 1
        self.dt_sum += dt
        n = self.n
        m, m2 = self.mean, self.m2
        for i in range(3):
            d = float(x[i]) - m[i]
            m[i] += d / n
            m2[i] += d * (float(x[i]) - m[i])

    @property
    def std(self) -> np.ndarray:
        if self.n < 2:
            return np.full(3, math.nan)
        return np.sqrt(np.asarray(self.m2) / (self.n - 1))

    @property
    def dt(self) -> float:
        return self.dt_sum / self.n if self.n else math.nan


@dataclass
class StationaryNoise:
    """Noise measured at rest: per-axis per-sample std, and the white density of the
    part that integrates (block means, module doc)."""

    gyro_std: np.ndarray          # rad/s per axis, at the sampling rate (vibration included)
    accel_std: np.ndarray         # m/s^2 per axis
    dt: float                     # mean sample interval [s]
    samples: int
    gyro_block_density: np.ndarray | None = None   # rad/s/sqrt(Hz) per axis, from block means
    accel_block_density: np.ndarray | None = None

    @property
    def gyro_filter_density(self) -> np.ndarray:
        """The density for the filter's process noise: from block means when there
        were enough blocks, else the per-sample one."""
        return self.gyro_block_density if self.gyro_block_density is not None else self.gyro_density

    @property
    def accel_filter_density(self) -> np.ndarray:
        return self.accel_block_density if self.accel_block_density is not None else self.accel_density

    @property
    def gyro_density(self) -> np.ndarray:
        """rad/s/sqrt(Hz) per axis: sigma sqrt(dt)."""
        return self.gyro_std * math.sqrt(self.dt)

    @property
    def accel_density(self) -> np.ndarray:
        """m/s^2/sqrt(Hz) per axis."""
        return self.accel_std * math.sqrt(self.dt)


def block_density(t: np.ndarray, x: np.ndarray, blocks=(0.1, 0.5), min_blocks: int = 20) -> np.ndarray | None:
    """Per-axis white density of the low-frequency part of x (n, 3): for each block
    length T, sqrt(T Var(means of consecutive T-long blocks)); the largest over T.
    None with fewer than min_blocks blocks of the shortest length."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    best = None
    for T in blocks:
        k = np.floor((t - t[0]) / T).astype(np.int64)
        n_b = int(k[-1])          # the last (partial) block is dropped
        if n_b < min_blocks:
            continue
        keep = k < n_b
        cnt = np.bincount(k[keep], minlength=n_b).astype(float)
        ok = cnt >= 0.5 * np.median(cnt)
        means = np.stack([np.bincount(k[keep], weights=x[keep, j], minlength=n_b) for j in range(x.shape[1])],
                         axis=1) / np.maximum(cnt, 1.0)[:, None]
        means = means[ok]
        if len(means) < min_blocks:
            continue
        # the blocks' true mean may drift (bias instability) over a long stand: first differences
        d = np.diff(means, axis=0)
        nd = np.sqrt(T * np.mean(d * d, axis=0) / 2.0)
        best = nd if best is None else np.maximum(best, nd)
    return best


class StationaryNoiseMeter:
    """Collects IMU samples while an external speed (GNSS) says the vehicle stands,
    and gives their per-axis noise. The samples of a stationary stretch are held
    back by `guard` seconds and the stretch's first `guard` seconds are dropped too,
    so the start and the end of motion do not leak in. Each stretch is accumulated
    separately (its own mean: the levelling may differ between stops); the result
    pools the stretches' variances.

    speed_max: m/s, a speed hint above this (or none for `hint_timeout`) means moving.
    The timeout follows the hints' own rate (at least 2.5 intervals): at 1 Hz GNSS
    every hint is about 1 s old when the next arrives, and a fixed 1 s timeout took
    each of them for "no recent hint", so an idling vehicle was never measured.
    """

    TIMEOUT_INTERVALS = 2.5      # hint intervals without a hint that mean "no recent hint"
    MAX_INTERVAL = 5.0           # s: a longer pause between hints is a gap, not the rate

    def __init__(self, speed_max: float = 0.1, hint_timeout: float = 1.0, guard: float = 1.0,
                 min_samples: int = 50) -> None:
        self.speed_max = speed_max
        self.hint_timeout = hint_timeout
        self.guard = guard
        self.min_samples = min_samples
        self._t_hint = -math.inf
        self._hint_dt = 0.0             # interval between the last two hints
        self._slow_since = math.inf     # time since which every hint was slow
        self._held: list = []           # (t, dt, gyro, accel) not yet accepted
        self._g = RunningMoments()
        self._a = RunningMoments()
        self._pool: list[tuple[RunningMoments, RunningMoments]] = []
        self._t_last: float | None = None
        self._cur: deque = deque(maxlen=30000)   # accepted samples (t, gyro, accel) of the current stretch
        self._blocks: list = []         # (n, gyro block density, accel block density) per stretch

    @property
    def timeout(self) -> float:
        """s without a hint after which there is no recent hint."""
        return max(self.hint_timeout, self.TIMEOUT_INTERVALS * self._hint_dt)

    @property
    def guard_time(self) -> float:
        """s held back at each end of a stand: `guard`, and at least 1.5 hint
        intervals (a start between two 1 Hz hints is seen only at the next one)."""
        return max(self.guard, 1.5 * self._hint_dt)

    def speed_hint(self, t: float, speed: float) -> None:
        if not (math.isfinite(t) and math.isfinite(speed)):
            return
        dt = t - self._t_hint
        paused = dt > self.timeout         # judged on the rate before this hint
        if 0.0 < dt <= self.MAX_INTERVAL:
            self._hint_dt = dt
        if speed > self.speed_max:
            self._end_stretch()
            self._slow_since = math.inf
        elif not math.isfinite(self._slow_since) or paused:
            self._slow_since = t
        self._t_hint = t

    def moving(self, t: float) -> bool | None:
        """True / False from the speed hints (None: no recent hint, or in the guard time)."""
        if t - self._t_hint > self.timeout:
            return None
        if not math.isfinite(self._slow_since):
            return True
        return False if t - self._slow_since >= self.guard_time else None

    def _end_stretch(self) -> None:
        self._held.clear()
        if self._g.n >= 2:
            self._pool.append((self._g, self._a))
            self._close_blocks()
        self._g, self._a = RunningMoments(), RunningMoments()
        self._cur.clear()

    def _close_blocks(self) -> None:
        if len(self._cur) < self.min_samples:
            return
        arr = np.array([(c[0], *c[1], *c[2]) for c in self._cur])
        bg, ba = self._block_pair(arr)
        if bg is not None and ba is not None:
            self._blocks.append((len(self._cur), bg, ba))

    BLOCKS = (0.5, 1.0)          # s: the noise below ~1 Hz, what the filter integrates as a random walk
    SHORT_BLOCKS = (0.1,)        # a stand too short for them (< 10 s)

    @classmethod
    def _block_pair(cls, arr):
        """(gyro, accel) block densities of a stretch (n, 7: t, gyro, accel)."""
        for blocks in (cls.BLOCKS, cls.SHORT_BLOCKS):
            bg = block_density(arr[:, 0], arr[:, 1:4], blocks)
            ba = block_density(arr[:, 0], arr[:, 4:7], blocks)
            if bg is not None and ba is not None:
                return bg, ba
        return None, None

    def add(self, t: float, gyro, accel) -> None:
        """One IMU sample (finite values only; the caller skips flagged ones)."""
        dt = t - self._t_last if self._t_last is not None else math.nan
        self._t_last = t
        if not (math.isfinite(dt) and 0.0 < dt < 0.5):
            return
        guard = self.guard_time
        if t - self._t_hint > self.timeout or t - self._slow_since < guard:
            if self._held or self._g.n:
                self._end_stretch()
            return
        self._held.append((t, dt, gyro, accel))
        # a sample is accepted once the vehicle was still at rest `guard` s later
        while self._held and self._held[0][0] < t - guard:
            tt, d, g, a = self._held.pop(0)
            self._g.add(g, d)
            self._a.add(a, d)
            self._cur.append((tt, tuple(g), tuple(a)))

    def result(self) -> StationaryNoise | None:
        """The pooled noise of every stretch so far (None below min_samples)."""
        parts = self._pool + ([(self._g, self._a)] if self._g.n >= 2 else [])
        n = sum(g.n for g, _ in parts)
        if n < self.min_samples:
            return None
        dof = sum(g.n - 1 for g, _ in parts)
        vg = sum(np.asarray(g.m2) for g, _ in parts) / dof
        va = sum(np.asarray(a.m2) for _, a in parts) / dof
        dt = sum(g.dt_sum for g, _ in parts) / n
        blocks = list(self._blocks)
        if len(self._cur) >= self.min_samples:
            arr = np.array([(c[0], *c[1], *c[2]) for c in self._cur])
            bg, ba = self._block_pair(arr)
            if bg is not None and ba is not None:
                blocks.append((len(arr), bg, ba))
        bgd = bad = None
        if blocks:
            w = np.array([b[0] for b in blocks], float)
            bgd = np.sqrt(sum(wi * b[1] ** 2 for wi, b in zip(w, blocks)) / w.sum())
            bad = np.sqrt(sum(wi * b[2] ** 2 for wi, b in zip(w, blocks)) / w.sum())
        return StationaryNoise(np.sqrt(vg), np.sqrt(va), dt, n, bgd, bad)


# ---------------------------------------------------------------------------- offline

def allan_deviation(x: np.ndarray, dt: float, taus: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a rate sequence x (n, k) sampled every dt.

    sigma^2(tau) = 1 / (2 tau^2 (N - 2m)) sum_j (theta_{j+2m} - 2 theta_{j+m} + theta_j)^2
    with theta the integrated signal and tau = m dt (IEEE Std 952, annex C).
    Returns (taus, adev (len(taus), k)); taus default to ~10 per decade from dt to
    a ninth of the record.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    if n < 9:
        raise ValueError(f"Allan deviation needs at least 9 samples, got {n}")
    if taus is None:
        m_max = max(1, n // 9)
        ms = np.unique(np.round(np.logspace(0, math.log10(m_max), 10 * max(1, int(math.log10(m_max)) + 1)))
                       .astype(int))
    else:
        ms = np.unique(np.maximum(1, np.round(np.asarray(taus, float) / dt).astype(int)))
        ms = ms[ms <= (n - 1) // 2]
    theta = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0) * dt])
    out = []
    for m in ms:
        d = theta[2 * m:] - 2.0 * theta[m:-m] + theta[:-2 * m]
        tau = m * dt
        out.append(np.sqrt(np.mean(d * d, axis=0) / (2.0 * tau * tau)))
    return ms * dt, np.array(out)


@dataclass
class AllanFit:
    """Noise terms read off an Allan deviation curve (one axis)."""

    random_walk: float        # N [unit/sqrt(Hz)]: the -1/2 slope line at tau = 1 s
    bias_instability: float   # B [unit]: minimum of the curve / 0.664
    tau_min: float            # tau of the minimum [s]


def fit_allan(taus: np.ndarray, adev: np.ndarray) -> AllanFit:
    """Angle / velocity random walk and bias instability of one axis.

    N: least squares of log adev = log N - 1/2 log tau over the taus up to the
    curve's minimum whose local slope is within [-0.75, -0.25] (white-noise region);
    without such a region the first point's adev sqrt(tau). B = min(adev) / 0.664
    (the flicker floor, IEEE 952 table C.2)."""
    taus = np.asarray(taus, float)
    adev = np.asarray(adev, float)
    k = int(np.argmin(adev))
    lt, la = np.log(taus[:k + 1]), np.log(adev[:k + 1])
    if len(lt) >= 3:
        slope = np.gradient(la, lt)
        sel = (slope > -0.75) & (slope < -0.25)
    else:
        sel = np.zeros(len(lt), bool)
    if np.count_nonzero(sel) >= 2:
        logn = float(np.mean(la[sel] + 0.5 * lt[sel]))
        n = math.exp(logn)
    else:
        n = float(adev[0] * math.sqrt(taus[0]))
    return AllanFit(n, float(adev[k]) / 0.664, float(taus[k]))


def stationary_segments(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, window: float = 1.0,
                        min_length: float = 10.0, gyro_step: float = math.radians(0.3),
                        accel_step: float = 0.05, speed_t: np.ndarray | None = None,
                        speed: np.ndarray | None = None, speed_max: float = 0.1) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) of the stretches where the vehicle stands.

    The record is cut into `window` s blocks. At rest the mean of a block differs
    from the next block's only by noise (vibration averages out over a second);
    driving changes it (turns, accelerations, the gravity direction on a slope).
    A block is at rest when its mean gyro and accelerometer differ from both
    neighbours' by less than max(step, 5 standard errors) per axis, and (with a
    speed record, e.g. GNSS) the speed in it is below speed_max. Runs of such
    blocks of at least min_length s are returned, one block trimmed at each end.
    """
    t = np.asarray(t, float)
    gyro = np.asarray(gyro, float)
    accel = np.asarray(accel, float)
    if len(t) < 3:
        return []
    edges = np.arange(t[0], t[-1] + window, window)
    idx = np.searchsorted(t, edges)
    blocks = [(int(a), int(b)) for a, b in zip(idx[:-1], idx[1:]) if b - a >= 3]
    if len(blocks) < 3:
        return []
    mg = np.array([gyro[a:b].mean(axis=0) for a, b in blocks])
    ma = np.array([accel[a:b].mean(axis=0) for a, b in blocks])
    sg = np.array([gyro[a:b].std(axis=0) / math.sqrt(b - a) for a, b in blocks])
    sa = np.array([accel[a:b].std(axis=0) / math.sqrt(b - a) for a, b in blocks])

    def close(m, s, step, i, j):
        lim = np.maximum(step, 5.0 * np.hypot(s[i], s[j]))
        return bool(np.all(np.abs(m[i] - m[j]) <= lim))

    rest = np.zeros(len(blocks), bool)
    for i in range(len(blocks)):
        nb = [j for j in (i - 1, i + 1) if 0 <= j < len(blocks)]
        rest[i] = all(close(mg, sg, gyro_step, i, j) and close(ma, sa, accel_step, i, j) for j in nb)
        if rest[i] and speed is not None and speed_t is not None and len(speed_t):
            a, b = blocks[i]
            m = (speed_t >= t[a]) & (speed_t <= t[b - 1])
            if np.any(m) and float(np.max(speed[m])) > speed_max:
                rest[i] = False
    out = []
    i = 0
    while i < len(blocks):
        if not rest[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(blocks) and rest[j + 1]:
            j += 1
        if j - i + 1 >= 3:
            a, b = blocks[i + 1][0], blocks[j - 1][1]
            if t[b - 1] - t[a] >= min_length - 1e-9:
                out.append((a, b))
        i = j + 1
    return out


def quantisation_variance(resolution: float) -> float:
    """Variance a uniform quantiser of step `resolution` adds (resolution^2 / 12)."""
    return resolution * resolution / 12.0


# ---------------------------------------------------------------------------- roll mount

@dataclass
class RollCalibration:
    """Mount roll and pitch separated from the ground's slope (two stands, 180 deg apart)."""

    mount_roll: float            # rad: roll of the IMU axes in the vehicle frame
    mount_pitch: float           # rad
    ground_roll: float           # rad: cross-slope seen by the vehicle in the first stand
    ground_pitch: float          # rad
    residual: float              # rad, the misfit of the two gravity directions
    heading_change: float        # rad, the turn between the stands (from the gyro), nan if unknown


def mount_from_two_stands(f1, f2, yaw_mount: float = 0.0) -> RollCalibration:
    """Mount roll and pitch from the mean specific force of two stands on the same
    spot, the vehicle turned by 180 deg between them.

    On a plane the vehicle's z axis is the plane's normal in both stands and its
    x, y axes are turned by 180 deg about it, so in vehicle axes the gravity
    directions satisfy u2^v = diag(-1, -1, 1) u1^v exactly. The IMU measures
    u_i^b = C_v^b u_i^v with C_b^v = euler_to_dcm(roll_m, pitch_m, yaw_m). Two unit
    vectors give four equations for the two mount angles and the two slope
    angles; they are solved by Gauss-Newton from the small-angle solution
    roll_m = (roll_1 + roll_2) / 2, pitch_m = (pitch_1 + pitch_2) / 2 (docs).
    """
    from canav.nav.alignment import level_from_specific_force
    f1 = np.asarray(f1, float).reshape(3)
    f2 = np.asarray(f2, float).reshape(3)
    u1 = f1 / np.linalg.norm(f1)
    u2 = f2 / np.linalg.norm(f2)
    r1, p1 = level_from_specific_force(f1)
    r2, p2 = level_from_specific_force(f2)

    def resid(x):
        rm, pm, rg, pg = x
        cbv = attitude.euler_to_dcm(rm, pm, yaw_mount)
        # specific force at rest in vehicle axes on a slope (rg, pg): f^v = C_n^v (0, 0, -g)
        cvn = attitude.euler_to_dcm(rg, pg, 0.0)
        fv1 = cvn.T @ np.array([0.0, 0.0, -1.0])
        fv2 = np.diag([-1.0, -1.0, 1.0]) @ fv1
        return np.concatenate([cbv.T @ fv1 - u1, cbv.T @ fv2 - u2])

    x = np.array([0.5 * (r1 + r2), 0.5 * (p1 + p2), 0.5 * (r1 - r2), 0.5 * (p1 - p2)])
    for _ in range(20):
        r = resid(x)
        J = np.empty((6, 4))
        for k in range(4):
            e = np.zeros(4)
            e[k] = 1e-7
            J[:, k] = (resid(x + e) - resid(x - e)) / 2e-7
        dx = np.linalg.lstsq(J, -r, rcond=None)[0]
        x = x + dx
        if float(np.max(np.abs(dx))) < 1e-12:
            break
    res = float(np.linalg.norm(resid(x)))
    roll_m, pitch_m, roll_g, pitch_g = (float(v) for v in x)
    return RollCalibration(roll_m, pitch_m, roll_g, pitch_g, res, math.nan)


class VibrationLevel:
    """The high-frequency level of the IMU output at rest and while driving.

    Engine vibration grows with the engine's load; its spectrum's shape (harmonics of
    the firing frequency, structural broadband) stays. The variance of each sample
    about the centred mean of its `half` neighbours either side (a high-pass that
    keeps what is above ~1 / (2 half dt) and removes the vehicle's motion at 100 Hz)
    is tracked per axis, separately at rest and in motion (exponential windows of
    `window` s); `ratio()` is, per sensor, the largest axis's moving variance over
    the largest axis's resting one: the factor by which the vibration's power - and
    with it the low-frequency part that the stands measured - has grown. Only for
    output rates >= min_rate: at lower rates the high-pass cannot tell vibration from
    motion (and the vibration is aliased anyway).
    """

    def __init__(self, half: int = 5, window: float = 10.0, min_rate: float = 50.0, min_time: float = 5.0) -> None:
        self.half = half
        self.window = window
        self.min_rate = min_rate
        self.min_time = min_time
        self._buf: list = []
        self._rest = None       # (weight [s], var gyro (3), var accel (3))
        self._move = None

    def add(self, t: float, dt: float, gyro, accel, moving: bool | None) -> None:
        """One sample; moving: True / False / None (unknown: not counted)."""
        if not (dt > 0.0 and dt < 1.0 / self.min_rate):
            self._buf.clear()
            return
        self._buf.append((dt, gyro[0], gyro[1], gyro[2], accel[0], accel[1], accel[2], moving))
        n = 2 * self.half + 1
        if len(self._buf) < 10 * n:
            return
        arr = np.array([b[:7] for b in self._buf], float)
        flags = [b[7] for b in self._buf]
        self._buf = self._buf[-(n - 1):]
        x = arr[:, 1:]
        k = np.ones(n) / n
        ma = np.stack([np.convolve(x[:, j], k, mode="valid") for j in range(6)], axis=1)
        hp = x[self.half:len(x) - self.half] - ma
        fl = flags[self.half:len(flags) - self.half]
        dts = arr[self.half:len(arr) - self.half, 0]
        for state in (True, False):
            sel = np.array([f is state for f in fl])
            if not sel.any():
                continue
            w_new = float(dts[sel].sum())
            v_new = np.mean(hp[sel] ** 2, axis=0) * n / (n - 1)
            cur = self._move if state else self._rest
            if cur is None:
                cur = (w_new, v_new)
            else:
                w0, v0 = cur
                f = math.exp(-w_new / self.window) if state else 1.0   # at rest: the whole history
                w = w0 * f + w_new
                cur = (w, (v0 * w0 * f + v_new * w_new) / w)
            if state:
                self._move = cur
            else:
                self._rest = cur

    def ratio(self) -> tuple[float, float] | None:
        """(gyro, accel) variance ratio moving / at rest, None until both are known."""
        if self._rest is None or self._move is None:
            return None
        if self._rest[0] < self.min_time or self._move[0] < self.min_time:
            return None
        vr, vm = self._rest[1], self._move[1]
        g = float(np.max(vm[:3])) / max(float(np.max(vr[:3])), 1e-30)
        a = float(np.max(vm[3:])) / max(float(np.max(vr[3:])), 1e-30)
        return g, a
