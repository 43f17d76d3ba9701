"""A vibration tone aliased near 0 Hz: found in the IMU's own samples and subtracted.

An IMU that point-samples its output (a decimating sensor whose anti-aliasing
filter does not reach down to half its output rate) shows an engine harmonic of
frequency F at its alias |F - m f_s|. At a 100 Hz output rate a firing frequency
of 50.1 Hz puts its second harmonic (100.2 Hz) at 0.2 Hz on every axis at once:
a slow swing of degrees per second and tenths of m/s^2. No white-noise or
Gauss-Markov model describes it: integrated, it swings the attitude by a degree
every few seconds, GNSS sees the swing, and the filter reads it as roll, pitch
and heading. Derivation, tests and figures: docs/derivations/noise-latency-mount.md,
"A vibration tone aliased near 0 Hz".

- Heterodyne. The sample clock jitters, so the alias is no clean line (its phase
  wanders by radians within a second), but the harmonic is one in the sample
  times: y_k = Re{C exp(i 2 pi F t_k)}. Each block (`block` s) keeps
  z_b = mean(y_k h_k) and H_b = mean(h_k), h_k = exp(-i 2 pi m f_c t_k) for m in
  `multiples` (f_c the nominal rate), which holds the harmonic at the steady
  offset F - m f_c whatever the clock did.
- Motion out. A motion x constant over a block adds x H_b to z_b: z_b - S_b H_b
  with S the block means' local quadratic over `motion_smooth` s takes the
  vehicle's slow motion out. A multiple is searched only while the clock
  scrambles its heterodyne's phase (coherence over motion_smooth below
  `scrambled`): with a steady clock it is the identity and a vehicle's own
  periodic motion would be found as well.
- Search. Over the last `window` s, a local peak of the summed normalised
  periodograms whose power stands `detect_ratio` times above the median 2.5-6
  resolution cells either side on `min_channels` channels, refined between its
  bins; with none, the recent finds' offset fitted on the last `recall` s.
- Fit. The tone's share of the processed z_b is linear in C (the same
  operations applied to the model): weighted least squares per channel
  (`memory` s), a channel kept when C is `fit_chi2` above its uncertainty,
  over the window and over its last `recall` s or `recall_cycles` cycles; a
  channel that showed the tracked tone within `hold_missed` s and misses it
  in one fit keeps its amplitude, carried on in phase.
- Subtract while it pays. Each channel's model is subtracted from its samples
  while, over the last `validate` s of block means (S taken out of both), the
  raw follows the model (regression >= `keep_gain`) and the subtraction removes
  at least `keep_share` of the power, and for at most `stale` s after the tone
  was last found (the engine's load changes in a turn and its harmonics sweep).
- Loose tone. The largest power the tone has shown per channel, on the channels
  not subtracted from now (`loose`), is what the filter's process noise has to
  carry meanwhile (MeasuredImuNoise.set_tone).

Without a tone nothing is changed: the output is then the input, bit for bit.
Pure numerics: no I/O.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from canav.nav.validate import require

CHANNELS = 6     # gyro x, y, z [rad/s], accelerometer x, y, z [m/s^2]
ACCEL = 3        # the channel of accelerometer x: gyro axis k is channel k, accelerometer axis k ACCEL + k
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ToneConfig:
    """Search and subtraction of a vibration tone aliased near 0 Hz."""

    enabled: bool = True
    multiples: tuple = (1, 2)     # the nominal rate's multiples heterodyned; 0 (the samples as they are,
                                  # for a steady-clock IMU) finds a vehicle's own periodic motion too
    block: float = 0.1            # s, the block means the search runs on
    window: float = 20.0          # s of block means searched
    refit: float = 2.0            # s between two fits while a tone is tracked
    f_min: float = 0.15           # Hz, smallest offset searched (3 cycles in the window)
    f_max: float = 2.0            # Hz, largest (a faster alias integrates to little)
    detect_ratio: float = 10.0    # a channel's peak over its periodogram 2.5-6 cells either side
    min_channels: int = 3         # channels that must show the tone at one frequency
    memory: float = 5.0           # s, time constant of the fit's weights (newest blocks weigh most)
    fit_chi2: float = 30.0        # a channel's fitted amplitude over its uncertainty (chi-square, 2 dof)
    motion_smooth: float = 1.5    # s, local quadratic of the block means taken as the vehicle's motion
    recall: float = 6.0           # s of blocks the last tone's frequency is fitted on when no peak is found,
                                  # and the channels that show the tone now are judged on ...
    recall_cycles: float = 2.5    # ... or the time of this many of the tone's cycles if longer (at most `window`)
    stale: float = 4.5            # s after which a tone not found again is not subtracted
    hold_missed: float = 4.5      # s a channel that missed the tracked tone in a fit keeps its last amplitude
    search: float = 3.0           # s between two searches while no tone is known
    search_every: int = 5         # while a tone is tracked, the full search every this many refits
    validate: float = 3.0         # s over which the subtraction must pay
    keep_gain: float = 0.6        # regression of the raw block means on the model's (> 0.5: it pays)
    keep_share: float = 0.1       # ... and the share of their power the subtraction removes
    scrambled: float = 0.5        # a heterodyne is searched while its phase's coherence over motion_smooth is below
    max_gap: float = 0.5          # s, a longer break in the samples starts the search afresh
    rate_samples: int = 100       # sample intervals before the nominal rate is taken (ToneCanceller._rate)
    bandwidth: float = 1.0        # Hz (two-sided) a loose tone's power is spread over in the process noise

    def __post_init__(self) -> None:
        require(self, positive=("block", "window", "refit", "f_min", "f_max", "detect_ratio", "memory", "fit_chi2",
                                "motion_smooth", "recall", "recall_cycles", "stale", "hold_missed", "search",
                                "validate", "keep_gain", "keep_share", "scrambled", "max_gap", "bandwidth"),
                at_least_one=("min_channels", "rate_samples", "search_every"))
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled: expected true or false, got {self.enabled!r}")
        # whole numbers (YAML's loader may hand them over as floats)
        m = tuple(int(x) if isinstance(x, float) and x.is_integer() else x for x in self.multiples)
        if not m or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 10 for x in m) \
                or len(set(m)) != len(m):
            raise ValueError(f"multiples: expected distinct integers 0..10, got {self.multiples!r}")
        object.__setattr__(self, "multiples", m)
        if self.min_channels > CHANNELS:
            raise ValueError(f"min_channels: expected <= {CHANNELS}, got {self.min_channels!r}")
        if not self.f_min < self.f_max:
            raise ValueError(f"f_max: expected > f_min ({self.f_min!r}), got {self.f_max!r}")
        if not self.f_max <= 0.25 / self.block:
            raise ValueError(f"f_max: expected <= a quarter of the block rate ({0.25 / self.block!r} Hz),"
                             f" got {self.f_max!r}")
        if not self.f_min * self.window >= 2.0:
            raise ValueError(f"f_min: expected >= 2 cycles in the window ({2.0 / self.window!r} Hz),"
                             f" got {self.f_min!r}")
        if not 0.5 <= self.keep_gain <= 1.0:
            raise ValueError(f"keep_gain: expected 0.5 .. 1, got {self.keep_gain!r}")
        if not self.validate <= self.window:
            raise ValueError(f"validate: expected <= window ({self.window!r} s), got {self.validate!r}")


@dataclass
class Tone:
    """The fitted tone: channel i is Re{C_i exp(i 2 pi f (t - t_ref))} in the samples."""

    f: float                 # Hz, the physical frequency (m f_c + the offset)
    t_ref: float             # s
    re: tuple                # (6,) Re C_i, 0 on a channel without the tone
    im: tuple                # (6,) Im C_i
    multiple: int            # m of the heterodyne it was found in
    offset: float            # Hz, f - m f_c
    shows: tuple = (True,) * CHANNELS   # the channels it was fitted on

    def at(self, t: float) -> tuple:
        x = _TWO_PI * self.f * (t - self.t_ref)
        c, s = math.cos(x), math.sin(x)
        re, im = self.re, self.im
        return tuple(re[i] * c - im[i] * s for i in range(CHANNELS))


def _contrast(P: np.ndarray, k: int, cell: float, nfft: int) -> np.ndarray:
    """(6,) the power at bin k over the larger of the median powers 2.5-6
    resolution cells below and above it (outside the Hann window's main lobe):
    a tone stands far above both, the slope of a vehicle's own slow motion does not."""
    lo = np.arange(int(k - 6.0 * cell), int(k - 2.5 * cell) + 1) % nfft
    hi = np.arange(int(k + 2.5 * cell), int(k + 6.0 * cell) + 1) % nfft
    side = np.maximum(np.median(P[lo], axis=0), np.median(P[hi], axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(side > 0.0, P[k] / side, 0.0)


def find_tone(t: np.ndarray, z: np.ndarray, cfg: ToneConfig, f_c: float,
              usable: tuple | None = None) -> Tone | None:
    """The tone in the heterodyned block means z (n_mult, m, 6) at the block times
    t (m,), or None. Blocks cfg.block apart (a uniform grid). z[j] is the block
    mean of y_k exp(-i 2 pi cfg.multiples[j] f_c t_k); `usable`: the multiples
    searched (all when None).

    A tone is a local peak of the summed per-channel periodogram between f_min and
    f_max whose contrast (_contrast) is at least detect_ratio on min_channels
    channels, refined between its bins. Returned with zero amplitudes
    (fit_amplitudes fits them)."""
    m = len(t)
    tc = t - t[-1]
    X = np.column_stack([np.ones(m), tc])
    hann = np.hanning(m)[:, None]
    nfft = 2 * (1 << max(0, (m - 1).bit_length()))
    cell = nfft / m                                   # bins per resolution cell (1 / window)
    freqs = np.fft.fftfreq(nfft, cfg.block)
    df = float(freqs[1] - freqs[0])
    best = None
    multiples = cfg.multiples
    for j, mult in enumerate(multiples):
        if usable is not None and mult not in usable:
            continue
        zj = z[j]
        coef, *_ = np.linalg.lstsq(X, zj, rcond=None)      # the slow trend out
        zh = (zj - X @ coef) * hann
        P = np.abs(np.fft.fft(zh, nfft, axis=0)) ** 2
        af = np.abs(freqs)
        inband = (af >= cfg.f_min) & (af <= cfg.f_max)
        if mult == 0:
            # a real series: its spectrum is symmetric, and its sides must not reach 0 Hz
            inband &= freqs >= 7.0 * cell * df
        band = np.nonzero(inband)[0]
        if len(band) < 8:
            continue
        med = np.median(P[band], axis=0)
        if not np.all(med > 0.0):
            continue
        score = np.sum(np.minimum(P[band] / med, 10.0 * cfg.detect_ratio), axis=1)
        # the local maxima (within two cells) of the score, best first
        order = np.argsort(score)[::-1]
        taken: list = []
        for i in order[:64]:
            if all(abs(int(band[i]) - int(band[q])) > 2.0 * cell for q in taken):
                taken.append(i)
                if len(taken) == 3:
                    break
        for i in taken:
            k = int(band[i])
            if not (score[i] >= score[max(i - 1, 0)] and score[i] >= score[min(i + 1, len(band) - 1)]):
                continue
            ratio = _contrast(P, k, cell, nfft)
            n_ok = int(np.count_nonzero(ratio >= cfg.detect_ratio))
            key = (n_ok, float(score[i]))
            if best is None or key > best[0]:
                best = (key, j, k, i, ratio, score, band, zh, med)
    if best is None:
        return None
    (n_ok, _), j, k, i, ratio, score, band, zh, med = best
    if n_ok < cfg.min_channels:
        return None
    # the peak refined between its neighbouring bins: the summed normalised power
    # of the windowed series' DFT, golden-section search
    w = 1.0 / med
    tt = np.arange(m) * cfg.block

    def power(f):
        e = np.exp(-1j * _TWO_PI * f * tt)
        return float(np.sum(np.abs(e @ zh) ** 2 * w))

    lo, hi = float(freqs[k]) - df, float(freqs[k]) + df
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    p1, p2 = power(x1), power(x2)
    for _ in range(14):
        if p1 > p2:
            hi, x2, p2 = x2, x1, p1
            x1 = hi - g * (hi - lo)
            p1 = power(x1)
        else:
            lo, x1, p1 = x1, x2, p2
            x2 = lo + g * (hi - lo)
            p2 = power(x2)
    off = 0.5 * (lo + hi)
    mult = multiples[j]
    return Tone(mult * f_c + off, float(t[-1]), (0.0,) * CHANNELS, (0.0,) * CHANNELS, mult, off)


def tone_sums(T: list, tone: Tone, f_c: float) -> tuple:
    """Per block of the sample times T (m arrays): (a, c, ub, tb), the block means of
    u_k h_k, conj(u_k) h_k and u_k (u_k = exp(i 2 pi f (t_k - t_ref)), h_k = exp(-i 2 pi
    M f_c t_k), M = tone.multiple; for M = 0 a = ub, c = conj(ub)) and of t_k. Each
    block's means depend on its own samples alone, so the sums of a run of blocks
    are those of its blocks' slice (fit_amplitudes' `sums`)."""
    n = np.array([len(x) for x in T])
    Ts = np.concatenate(T)
    starts = np.concatenate([[0], np.cumsum(n)[:-1]])
    u = np.exp(1j * _TWO_PI * tone.f * (Ts - tone.t_ref))
    ub = np.add.reduceat(u, starts) / n
    if tone.multiple != 0:
        h = np.exp(-1j * _TWO_PI * ((tone.multiple * f_c * Ts) % 1.0))
        a = np.add.reduceat(u * h, starts) / n
        c = np.add.reduceat(np.conj(u) * h, starts) / n
    else:
        a, c = ub, np.conj(ub)
    return a, c, ub, np.add.reduceat(Ts, starts) / n


def fit_amplitudes(T: list, z: np.ndarray, H: np.ndarray, tone: Tone, f_c: float, n_smooth: int,
                   cfg: ToneConfig, sums: tuple | None = None) -> Tone:
    """The tone's complex amplitude C per channel (y_k = Re{C u_k}, u_k =
    exp(i 2 pi f (t_k - t_ref))) from the blocks' heterodyned means z (m, 6) as
    ToneCanceller._fit prepared them (heterodyne h_k = exp(-i 2 pi M f_c t_k),
    M = tone.multiple; H (m,) its block means; the slow part S of the block
    means (_slow_part over n_smooth blocks) times H subtracted when M >= 1), the
    sample times T (m arrays); `sums`: tone_sums(T, tone, f_c) when the caller has them.

    The tone's share of z_b, through the same operations, is linear in C:
    (C a'_b + C* c'_b) / 2 with a_b = mean(u_k h_k), c_b = mean(conj(u_k) h_k)
    and, for M >= 1, a'_b = a_b - H_b S(mean u)_b, c'_b = c_b - H_b S(mean conj u)_b.
    Real least squares in (Re C, Im C) and a complex trend, weighted (newest
    blocks weigh most, `memory` s). A channel whose C is not fit_chi2 above its
    own uncertainty (chi-square, 2 dof) gets none."""
    a, c, ub, tb = sums if sums is not None else tone_sums(T, tone, f_c)
    if tone.multiple != 0:
        mu = _slow_part(np.column_stack([ub.real, ub.imag]), n_smooth)
        mub = mu[:, 0] + 1j * mu[:, 1]
        a = a - H * mub
        c = c - H * np.conj(mub)
    tc = tb - tb[-1]
    m = len(tb)
    one = np.ones(m)
    # complex columns: Re C -> (a + c) / 2, Im C -> i (a - c) / 2, trend 1, i, t, i t
    cols = [0.5 * (a + c), 0.5j * (a - c), one + 0j, 1j * one, tc + 0j, 1j * tc]
    Xc = np.column_stack(cols)
    w = np.sqrt(np.exp(tc / cfg.memory))[:, None]
    X = np.vstack([Xc.real * w, Xc.imag * w])
    Z = np.vstack([z.real * w, z.imag * w])
    sol, *_ = np.linalg.lstsq(X, Z, rcond=None)
    r = Z - X @ sol
    s2 = np.sum(r * r, axis=0) / max(1, len(Z) - X.shape[1])
    cov = np.linalg.pinv(X.T @ X)[:2, :2]
    icov = np.linalg.pinv(cov)
    chi2 = np.einsum("ji,jk,ki->i", sol[:2], icov, sol[:2]) / np.where(s2 > 0, s2, np.inf)
    on = chi2 >= cfg.fit_chi2
    re = np.where(on, sol[0], 0.0)
    im = np.where(on, sol[1], 0.0)
    return dataclasses.replace(tone, re=tuple(float(v) for v in re), im=tuple(float(v) for v in im),
                               shows=tuple(bool(v) for v in on))


@lru_cache(maxsize=32)
def _smoother(m: int, n: int) -> np.ndarray:
    """(m, m) the local quadratic over n rows as a matrix: row i is the least-
    squares quadratic through the n rows centred on i (the first or last n at
    the ends) evaluated at i (Savitzky-Golay with its ends fitted)."""
    n = min(m, n if n % 2 else n + 1)
    h = n // 2
    B = np.zeros((m, m))
    for i in range(m):
        lo = min(max(0, i - h), m - n)
        x = np.arange(lo, lo + n) - i
        V = np.column_stack([np.ones(n), x, x * x])
        B[i, lo:lo + n] = np.linalg.pinv(V)[0]
    return B


def _slow_part(y: np.ndarray, n: int) -> np.ndarray:
    """The slow part of the rows y (m, k): a local quadratic over n rows
    (_smoother). A turn's ramps and bends pass it; an alias whose phase the
    clock scrambles mostly does not."""
    if n < 5 or len(y) < 5:
        return np.repeat(y.mean(axis=0, keepdims=True), len(y), axis=0)
    return _smoother(len(y), n) @ y


class ToneCanceller:
    """Finds a vibration tone in the IMU samples and subtracts it (module docstring).

    Parameters
    ----------
    cfg : ToneConfig.

    Attributes
    ----------
    tone : the fitted Tone, or None.
    active : (6,) bools, the channels the tone is subtracted from now.
    f_c : the IMU's nominal rate [Hz] once known (None before).
    power : (6,) the tone's power per channel, |C|^2 / 2 (median of the recent fits).
    loose : (gyro, accel) the largest power on a channel not subtracted from now.
    """

    def __init__(self, cfg: ToneConfig) -> None:
        self.cfg = cfg
        self._n_blocks = int(round(cfg.window / cfg.block))
        self._n_check = max(2, int(round(cfg.validate / cfg.block)))
        self._n_smooth = max(1, int(round(cfg.motion_smooth / cfg.block)))
        self.f_c = None
        self._rate_acc = (0, 0.0, 0.0)           # sample intervals counted, their sum [s] and sum of squares
        self._found: deque = deque(maxlen=30)   # (multiple, offset) of the tones found by their peak
        self._powers: deque = deque(maxlen=15)  # the recent fits' power per channel, |C|^2 / 2
        self.power = np.zeros(CHANNELS)          # ... their median
        self.loose = (0.0, 0.0)
        self.loose_channels = (False,) * CHANNELS   # per channel: the tone shown and not subtracted
        self.restart()

    def restart(self) -> None:
        """Forget the blocks and the tone (a gap in the samples, a new INS); the
        nominal rate is kept."""
        self.tone: Tone | None = None
        self.active = (False,) * CHANNELS
        self._any = False
        self._loose()
        # per block: (index, t, z (n_mult, 6), H (n_mult,), mean (6,), sample times)
        self._blocks: deque = deque(maxlen=self._n_blocks)
        self._ub: deque = deque(maxlen=self._n_check)   # the tone's unit phasor's block means (validation)
        self._n_fits = 0
        self._t_found = -math.inf  # block time of the last tone fitted
        self._t_shown = np.full(CHANNELS, -math.inf)   # ... per channel, of the last fit that showed it
        self._k = None            # index of the block being gathered
        self._bt: list = []       # its usable samples' times ...
        self._by: list = []       # ... and values
        self._t_last = None
        self._next_fit = -math.inf

    def _loose(self) -> None:
        """self.loose, (gyro, accel): the largest power per channel [(rad/s)^2,
        (m/s^2)^2] of the tone this IMU has shown (the median of its recent fits),
        on the channels it is not subtracted from now (0 before any tone was
        found): what the filter's process noise has to carry while the harmonic
        is loose (its alias anywhere, through 0 Hz as the load changes)."""
        loose = tuple(bool(not self.active[i] and self.power[i] > 0.0) for i in range(CHANNELS))
        g = max((self.power[i] for i in range(ACCEL) if loose[i]), default=0.0)
        a = max((self.power[i] for i in range(ACCEL, CHANNELS) if loose[i]), default=0.0)
        self.loose_channels = loose
        self.loose = (float(g), float(a))

    @property
    def subtracting(self) -> bool:
        """The tone is subtracted from at least one channel now."""
        return self._any

    def apply(self, t: float, gyro: tuple, accel: tuple, usable: bool) -> tuple[tuple, tuple]:
        """(gyro, accel) of the sample at t with the tone taken out of the active
        channels; `usable`: both halves may enter the search."""
        tl = self._t_last
        if tl is not None and not (0.0 < t - tl <= self.cfg.max_gap):
            self.restart()
            tl = None
        if tl is not None and self.f_c is None:
            self._rate(t - tl)
        self._t_last = t
        k = math.floor(t / self.cfg.block)
        if k != self._k:
            self._close_block()
            self._k = k
        if usable:
            self._bt.append(t)
            self._by.append(gyro + accel)
        if not self._any:
            return gyro, accel
        c = self.tone.at(t)
        on = self.active
        g = tuple(gyro[i] - c[i] if on[i] else gyro[i] for i in range(3))
        a = tuple(accel[i] - c[i + 3] if on[i + 3] else accel[i] for i in range(3))
        return g, a

    def _rate(self, dt: float) -> None:
        """The nominal rate in whole Hz, from the mean sample interval once that
        is certain: from rate_samples intervals on, when the rate's 3-sigma
        interval (the intervals' spread over sqrt(n)) lies within half a Hz of
        a whole number; after 20 rate_samples intervals the nearest whole number
        whatever the spread. A jittering clock's first 100 intervals alone put
        the rate half a Hz off on two seeds in ten (100.57 Hz read as 101)."""
        n, s, s2 = self._rate_acc
        n, s, s2 = n + 1, s + dt, s2 + dt * dt
        self._rate_acc = (n, s, s2)
        if n < self.cfg.rate_samples:
            return
        mean = s / n
        rate = 1.0 / mean
        sd = math.sqrt(max(s2 / n - mean * mean, 0.0))
        se_rate = sd / math.sqrt(n) / (mean * mean)
        whole = max(1, round(rate))
        if abs(rate - whole) + 3.0 * se_rate < 0.5 or n >= 20 * self.cfg.rate_samples:
            self.f_c = float(whole)
            self._mfc = np.array(self.cfg.multiples, dtype=float) * self.f_c

    # ---------------------------------------------------------------- blocks
    def _close_block(self) -> None:
        if self._k is None or not self._bt:
            self._bt, self._by = [], []
            return
        n = len(self._bt)
        tb = math.fsum(self._bt) / n
        T = np.array(self._bt)
        Y = np.array(self._by)
        self._bt, self._by = [], []
        if self.f_c is None:
            return
        raw = Y.sum(axis=0) / n
        # exp(-i 2 pi m f_c t), the phase reduced to cycles first (t is large)
        E = np.exp(-1j * _TWO_PI * ((self._mfc[:, None] * T[None, :]) % 1.0))    # (n_mult, n)
        z = E @ Y / n                                                             # (n_mult, 6)
        H = E.sum(axis=1) / n                                                     # (n_mult,)
        self._blocks.append((self._k, tb, z, H, raw, T))
        if self.tone is not None:
            self._ub.append(complex(np.exp(1j * _TWO_PI * self.tone.f * (T - self.tone.t_ref)).sum()) / n)
            self._judge()
        if tb >= self._next_fit and len(self._blocks) >= int(0.9 * self._n_blocks):
            self._next_fit = tb + (self.cfg.refit if self.tone is not None else self.cfg.search)
            self._fit()

    def _fit(self) -> None:
        k = np.array([b[0] for b in self._blocks], dtype=float)
        t = np.array([b[1] for b in self._blocks])
        z = np.stack([b[2] for b in self._blocks], axis=1)       # (n_mult, m, 6)
        H = np.stack([b[3] for b in self._blocks], axis=1)       # (n_mult, m)
        ybar = np.array([b[4] for b in self._blocks])            # (m, 6)
        # the vehicle's motion out of the heterodyned series: a motion x constant
        # over a block adds x H_b to z_b (H_b the block mean of the heterodyne), so
        # z_b - M_b H_b with M_b the slow part of the block means over
        # motion_smooth s (an alias whose phase the clock scrambles mostly does
        # not pass it). m = 0 keeps the block means themselves.
        n_smooth = self._n_smooth
        M = _slow_part(ybar, n_smooth)
        sub = np.array([mm != 0 for mm in self.cfg.multiples])
        z = np.where(sub[:, None, None], z - H[:, :, None] * M[None, :, :], z)
        # a heterodyne tells a harmonic from the vehicle's motion only where the
        # sample clock scrambles its phase within motion_smooth (a steady clock:
        # it is the identity, and the motion's own periodic parts would be found)
        L = max(1, n_smooth)
        Hn = H / np.maximum(np.abs(H), 1e-12)
        coh = np.abs(np.mean(Hn[:, L:] * np.conj(Hn[:, :-L]), axis=1)) if H.shape[1] > L else np.ones(len(H))
        usable = tuple(mm for j, mm in enumerate(self.cfg.multiples) if mm == 0 or coh[j] < self.cfg.scrambled)
        grid = np.arange(k[0], k[-1] + 1.0)
        if len(grid) > len(k):
            # blocks without a usable sample (bridged spikes, a jittered slow IMU):
            # interpolated onto the grid, unless too many are missing
            if len(grid) > 1.1 * len(k):
                self._no_tone()
                return
            t = np.interp(grid, k, t)
            zi = np.empty((z.shape[0], len(grid), CHANNELS), dtype=complex)
            for j in range(z.shape[0]):
                for i in range(CHANNELS):
                    zi[j, :, i] = np.interp(grid, k, z[j, :, i].real) + 1j * np.interp(grid, k, z[j, :, i].imag)
            z = zi
        self._n_fits += 1
        tracked = self.tone is not None and self._blocks[-1][1] - self._t_found <= self.cfg.stale
        if tracked and self._n_fits % self.cfg.search_every:
            # tracking: the tone in force refitted at its frequency, the full
            # search only every search_every refits
            tone = Tone(self.tone.f, float(t[-1]), (0.0,) * CHANNELS, (0.0,) * CHANNELS, self.tone.multiple,
                        self.tone.offset)
        else:
            tone = find_tone(t, z, self.cfg, self.f_c, usable)
        if len(grid) > len(k):
            z = z[:, (k - k[0]).astype(int)]     # the fits run on the blocks themselves
        T = [b[5] for b in self._blocks]
        if tone is not None:
            jm = self.cfg.multiples.index(tone.multiple)
            if tracked and self._n_fits % self.cfg.search_every:
                tone = self._drift(T, z[jm], H[jm], tone, n_smooth)
            sums = tone_sums(T, tone, self.f_c)
            tone = fit_amplitudes(T, z[jm], H[jm], tone, self.f_c, n_smooth, self.cfg, sums)
            # found means there now: the channels that show it in the last `recall` s
            q = self._recall_blocks(tone.offset)
            recent = fit_amplitudes(T[-q:], z[jm, -q:], H[jm, -q:], tone, self.f_c, n_smooth, self.cfg,
                                    tuple(x[-q:] for x in sums)).shows
            keep = np.asarray(tone.shows) & np.asarray(recent)
            re, im = np.where(keep, tone.re, 0.0), np.where(keep, tone.im, 0.0)
            if tracked and self.tone.multiple == tone.multiple \
                    and abs(tone.offset - self.tone.offset) < 1.0 / self.cfg.window:
                # a channel that showed the tracked tone within hold_missed s but
                # misses it in this fit (a little under fit_chi2 by chance) keeps the
                # amplitude it had, carried on in phase; it does not count as showing,
                # and _judge subtracts it only while that pays. Only for the same tone
                # (its frequency within a resolution cell of the one tracked)
                prev = np.asarray(self.tone.re) + 1j * np.asarray(self.tone.im)
                carried = prev * np.exp(1j * _TWO_PI * self.tone.f * (tone.t_ref - self.tone.t_ref))
                hold = ~keep & (prev != 0.0) & (float(t[-1]) - self._t_shown <= self.cfg.hold_missed)
                re, im = np.where(hold, carried.real, re), np.where(hold, carried.imag, im)
            self._t_shown = np.where(keep, float(t[-1]), self._t_shown)
            tone = dataclasses.replace(tone, re=tuple(float(v) for v in re), im=tuple(float(v) for v in im),
                                       shows=tuple(bool(v) for v in keep))
            if sum(tone.shows) < self.cfg.min_channels:
                tone = None
            elif tone.multiple != 0:
                self._found.append((tone.multiple, tone.offset))
        elif self._found and any(f[0] in usable for f in self._found):
            # the engine back at the load it had: its harmonic where it was (the
            # median of the recent finds), fitted on the last `recall` s (a turn in
            # the window hides its peak)
            mults = [f[0] for f in self._found if f[0] in usable]
            mult = max(set(mults), key=mults.count)
            off = float(np.median([f[1] for f in self._found if f[0] == mult]))
            jm = self.cfg.multiples.index(mult)
            q = self._recall_blocks(off)
            tone = fit_amplitudes(T[-q:], z[jm, -q:], H[jm, -q:],
                                  Tone(mult * self.f_c + off, float(T[-1][-1]), (0.0,) * CHANNELS,
                                       (0.0,) * CHANNELS, mult, off), self.f_c, n_smooth, self.cfg)
            if sum(tone.shows) < self.cfg.min_channels:
                tone = None
        if tone is None:
            # the model in force stays (a fit can fail by chance; _judge stops
            # subtracting it after `stale` s), but not for longer than a window
            if self.tone is not None and t[-1] - self._t_found > self.cfg.window:
                self._no_tone()
            return
        self.tone = tone
        self._t_found = float(t[-1])
        self._powers.append(0.5 * (np.asarray(tone.re) ** 2 + np.asarray(tone.im) ** 2))
        self.power = np.median(np.array(self._powers), axis=0)
        last = list(self._blocks)[-self._n_check:]
        Tq = [b[5] for b in last]
        nq = np.array([len(x) for x in Tq])
        st = np.concatenate([[0], np.cumsum(nq)[:-1]])
        ubq = np.add.reduceat(np.exp(1j * _TWO_PI * tone.f * (np.concatenate(Tq) - tone.t_ref)), st) / nq
        self._ub = deque(ubq.tolist(), maxlen=self._n_check)
        self._judge()

    def _recall_blocks(self, offset: float) -> int:
        """Blocks of the recent fits: `recall` s, or `recall_cycles` cycles of the
        tone's offset if longer, at most the window. Over fewer cycles the tone and
        the fit's complex trend are hard to tell apart: at 0.22 Hz 6 s hold 1.3
        cycles, and the recent fit dropped channels whose tone stood at 2 deg/s."""
        c = self.cfg
        span = max(c.recall, c.recall_cycles / max(abs(offset), 1e-9))
        return max(4, int(round(min(span, c.window) / c.block)))

    def _drift(self, T: list, z: np.ndarray, H: np.ndarray, tone: Tone, n_smooth: int) -> Tone:
        """The tracked tone's frequency corrected by its phase's drift between the
        window's two halves (each fitted at the frequency in force):
        df = arg(sum_i C2_i conj(C1_i)) / (2 pi dt), dt the halves' centres apart."""
        h = len(T) // 2
        if h < 8:
            return tone
        sums = tone_sums(T, tone, self.f_c)
        c1 = fit_amplitudes(T[:h], z[:h], H[:h], tone, self.f_c, n_smooth, self.cfg, tuple(x[:h] for x in sums))
        c2 = fit_amplitudes(T[h:], z[h:], H[h:], tone, self.f_c, n_smooth, self.cfg, tuple(x[h:] for x in sums))
        x = np.sum((np.asarray(c2.re) + 1j * np.asarray(c2.im)) * (np.asarray(c1.re) - 1j * np.asarray(c1.im)))
        if x == 0:
            return tone
        dt = 0.5 * (T[-1][-1] - T[0][0])
        df = float(np.angle(x)) / (_TWO_PI * dt)
        if abs(df) > 1.0 / self.cfg.window:
            return tone
        return dataclasses.replace(tone, f=tone.f + df, offset=tone.offset + df)

    def _no_tone(self) -> None:
        self.tone = None
        self._ub.clear()
        self._set_active((False,) * CHANNELS)

    def _judge(self) -> None:
        """Each channel active while the model in force pays over the last
        `validate` s of blocks (their slow part out of both): the regression of
        the raw block means on the model's at least `keep_gain` (above 1/2
        subtracting lowers the power of what the filter integrates, whatever the
        vehicle's own motion adds) and the power it removes at least
        `keep_share` of theirs; and not after `stale` s without a find."""
        q = self._n_check
        if self.tone is None or len(self._blocks) < q or \
                self._blocks[-1][1] - self._t_found > self.cfg.stale:
            # no tone, or none found lately (a turn: the harmonic sweeps away)
            self._set_active((False,) * CHANNELS)
            return
        last = list(self._blocks)[-q:]
        if len(self._ub) < q:
            self._set_active((False,) * CHANNELS)
            return
        ub = np.fromiter(self._ub, dtype=complex, count=q)
        mod = np.real(ub[:, None] * (np.asarray(self.tone.re) + 1j * np.asarray(self.tone.im))[None, :])
        raw = np.array([b[4] for b in last])
        # the vehicle's slow motion out of both (the fit's _slow_part)
        raw -= _slow_part(raw, self._n_smooth)
        mod -= _slow_part(mod, self._n_smooth)
        mm = (mod * mod).sum(axis=0)
        rm = (raw * mod).sum(axis=0)
        rr = (raw * raw).sum(axis=0)
        # it pays: the raw follows the model (gain), and subtracting it removes a
        # share of the power (2 rm - mm, out of rr) that chance does not give
        # hysteresis: an active channel stays while the subtraction still lowers the power
        on = self.active
        self._set_active(tuple(bool(mm[i] > 0.0 and (
            (rm[i] >= 0.5 * mm[i]) if on[i] else
            (rm[i] >= self.cfg.keep_gain * mm[i] and 2.0 * rm[i] - mm[i] >= self.cfg.keep_share * rr[i])))
            for i in range(CHANNELS)))

    def _set_active(self, active: tuple) -> None:
        self.active = active
        self._any = any(active)
        self._loose()
