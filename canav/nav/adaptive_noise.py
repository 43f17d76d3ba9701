"""Measurement and process noise adapted from the innovation sequence.

`InnovationScaler`: the measurement noise R of a type, by covariance matching.
`ProcessNoiseScaler`: the IMU's process noise, by the innovations' whiteness.
`CoastNoiseScaler`: the IMU's white-noise power while coasting, from the gaps' ends.
`fading_factor`, `coast_fading`: the navigation covariance faded at the fixes that end a coast.

For a consistent filter the innovation z = H x + v of a measurement type has
E[z z^T] = H P H^T + R. Over a window (an exponential one of time constant T)

    R_hat = <z z^T> - <H P H^T>

and the configured R is scaled by

    s = clip( sum_i (<z_i^2> - <(H P H^T)_ii>) / sum_i <R_ii>, 1, s_max )

(the trace form of Mohamed & Schwarz 1999, eq. 22; the same trace ratio as the
paper's fading factor, eq. 19-21, applied to R instead of P). The floor 1 keeps
the configured R as the least noise assumed: a window of small innovations never
makes the filter trust a sensor more than its configuration says. The ceiling
s_max bounds what a burst can do; beyond it the gate and the shift detection
decide. Only accepted innovations enter (rejected ones are outliers by the gate's
verdict). Derivation and the choice of T: docs/derivations/noise-latency-mount.md.
"""

from __future__ import annotations

import math

import numpy as np


def _floats(a) -> list:
    """A 1-D sequence as a list of Python floats."""
    return np.asarray(a, dtype=float).tolist()


class InnovationScaler:
    """Windowed covariance matching of one measurement type's R."""

    __slots__ = ("window", "max_scale", "min_weight", "_t", "_num", "_den", "_w", "scale", "count")

    def __init__(self, window: float = 30.0, max_scale: float = 10.0, min_weight: float = 20.0) -> None:
        self.window = window
        self.max_scale = max_scale
        self.min_weight = min_weight     # innovations (effective) before the scale moves from 1
        self._t: float | None = None
        self._num = 0.0
        self._den = 0.0
        self._w = 0.0
        self.scale = 1.0
        self.count = 0

    def reset(self) -> None:
        self._t = None
        self._num = self._den = self._w = 0.0
        self.scale = 1.0

    def add(self, t: float, z, s_diag, r_used, r_nominal) -> None:
        """One accepted innovation: z, diag(S) = diag(H P H^T) + r_used, and the
        nominal (unscaled) R diagonal."""
        if self._t is not None and t > self._t:
            f = math.exp(-(t - self._t) / self.window)
            self._num *= f
            self._den *= f
            self._w *= f
        if self._t is None or t > self._t:
            self._t = t
        zz = hph = rn = 0.0
        # as Python floats (the same values as float(z[i]) ...; no numpy scalars)
        for zi, si, ri, rni in zip(_floats(z), _floats(s_diag), _floats(r_used), _floats(r_nominal)):
            zz += zi * zi
            hph += si - ri
            rn += rni
        if not (math.isfinite(zz) and math.isfinite(hph) and rn > 0.0):
            return
        self._num += zz - hph
        self._den += rn
        self._w += 1.0
        self.count += 1
        if self._w >= self.min_weight and self._den > 0.0:
            s = self._num / self._den
            self.scale = self.max_scale if s > self.max_scale else (1.0 if s < 1.0 else s)


class ProcessNoiseScaler:
    """The scale of the IMU's white-noise power from the whiteness of the innovations.

    The innovations of a filter with the right gain are white (Mehra 1970), whatever
    its Q and R are otherwise. Too little gain, a process noise Q smaller than the
    IMU's (engine vibration aliased near DC, which no stand measures), leaves part
    of each error uncorrected for the next epoch: consecutive innovations are
    positively correlated. Too much gain makes them negatively correlated. Over an
    exponential window of time constant `window`, with the innovations whitened
    by their own predicted covariance, u_k = z_k / sqrt(diag S_k),

        rho = sum_k u_k . u_(k-1) / sum_k u_k . u_k

    over consecutive pairs (at most 2.5 mean intervals apart: a gap breaks the
    chain). Every `step()` (5 s, with the noise measured at rest), rho above
    `rho_high` multiplies the scale by `step_factor`, rho below `rho_low` divides
    it, within [1, max_scale]: the measured or configured noise stays the floor.
    Covariance matching of R (InnovationScaler) reads the same excess as a
    noisier sensor; a white excess is that, a correlated one is not. As Q grows
    the gain grows, the innovations whiten, and R's matching sees less excess.
    Derivation and the measured values: docs/derivations/noise-latency-mount.md,
    "Process noise from the innovations".

    Parameters
    ----------
    window : s, time constant of the sums.
    max_scale : ceiling of the power scale.
    rho_high, rho_low : the dead band of the lag-one autocorrelation.
    step_factor : the scale's change per step.
    min_weight : consecutive pairs (effective) before the scale moves.
    """

    __slots__ = ("window", "max_scale", "rho_high", "rho_low", "step_factor", "min_weight",
                 "_t", "_u", "_dt", "_c0", "_c1", "_w", "_new", "scale")

    MIN_NEW = 3          # consecutive pairs since the last step for the next one to move

    def __init__(self, window: float = 30.0, max_scale: float = 25.0, rho_high: float = 0.5,
                 rho_low: float = 0.25, step_factor: float = 1.25, min_weight: float = 20.0) -> None:
        self.window = window
        self.max_scale = max_scale
        self.rho_high = rho_high
        self.rho_low = rho_low
        self.step_factor = step_factor
        self.min_weight = min_weight
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._u: np.ndarray | None = None
        self._dt: float | None = None        # mean interval of the innovations
        self._c0 = self._c1 = self._w = 0.0
        self._new = 0                        # pairs since the last step
        self.scale = 1.0

    def add(self, t: float, z, s_diag) -> None:
        """One accepted innovation z with diag S = diag(H P- H^T) + diag R."""
        u = np.asarray(z, dtype=float) / np.sqrt(np.asarray(s_diag, dtype=float))
        if not np.isfinite(u).all() or (self._t is not None and t <= self._t):
            return
        if self._t is not None:
            dt = t - self._t
            f = math.exp(-dt / self.window)
            self._c0 *= f
            self._c1 *= f
            self._w *= f
            if self._dt is None:
                self._dt = dt
            if dt <= 2.5 * self._dt and self._u is not None and len(self._u) == len(u):
                self._c1 += float(u @ self._u)
                self._c0 += float(u @ u)
                self._w += 1.0
                self._new += 1
            self._dt += 0.05 * (min(dt, 10.0 * self._dt) - self._dt)
        self._t = t
        self._u = u

    def rho(self) -> float | None:
        """The windowed lag-one autocorrelation (None: too few pairs yet)."""
        if self._w < self.min_weight or self._c0 <= 0.0:
            return None
        return self._c1 / self._c0

    def step(self) -> float:
        """One step of the scale (every 5 s); returns it. Without new pairs since the
        last step (a GNSS gap: the window holds only old evidence) the scale stays."""
        if self._new < self.MIN_NEW:
            return self.scale
        self._new = 0
        r = self.rho()
        if r is not None:
            if r > self.rho_high:
                self.scale = min(self.max_scale, self.scale * self.step_factor)
            elif r < self.rho_low:
                self.scale = max(1.0, self.scale / self.step_factor)
        return self.scale


class CoastNoiseScaler:
    """The IMU's white-noise power while the INS coasts, from the first fix after each gap.

    ProcessNoiseScaler reads the error growth over one fix interval. An IMU error that
    changes over seconds to tens of seconds (engine vibration aliased to within a
    fraction of a hertz of DC acts as a wandering bias) hardly shows there and dominates
    a 15 s GNSS gap: on the mismatched road the first fix after a gap lay at
    (error / sigma)^2 = 3-30 (seed 9) and was rejected as an outlier until the
    innovation monitor reacquired. The fix that ends a coast measures that growth. By
    covariance matching over the gap ends (horizontal rows; a forgetting factor per
    gap end), the power's scale while coasting is

        s = clip( sum_k f^(K-k) (|z_k|^2 - tr R_k) / sum_k f^(K-k) tr(H P- H^T)_k / s_k, 1, max_scale )

    with s_k the scale the k-th coast ran with: P's growth over a gap is the process
    noise's, so tr(H P- H^T)_k / s_k is what the unscaled noise would have given (the
    part P had when the gap began is small against it; counted as scaled, it makes s
    smaller). The floor 1 keeps the measured or configured noise as the least assumed;
    the first gap of a run is coasted with it. Derivation: docs/derivations/noise-latency-mount.md,
    "Coasting noise from the gaps' ends".

    Parameters
    ----------
    forget : weight of the earlier gap ends at each new one.
    max_scale : ceiling of the power scale.
    """

    __slots__ = ("forget", "max_scale", "_num", "_den", "scale")

    def __init__(self, forget: float = 0.7, max_scale: float = 100.0) -> None:
        self.forget = forget
        self.max_scale = max_scale
        self._num = self._den = 0.0
        self.scale = 1.0

    def gap_end(self, z_h2: float, hph_h: float, r_h: float) -> None:
        """The fix that ended a coast (taken by the gate, or by a reacquisition that
        found the INS wrong): |z_h|^2, tr(H P- H^T) and tr R of its horizontal rows,
        P- as predicted with the current scale."""
        if not (math.isfinite(z_h2) and math.isfinite(hph_h) and math.isfinite(r_h) and hph_h > 0.0):
            return
        f = self.forget
        self._num = f * self._num + (z_h2 - r_h)
        self._den = f * self._den + hph_h / self.scale
        s = self._num / self._den
        self.scale = self.max_scale if s > self.max_scale else (1.0 if s < 1.0 else s)


def fading_factor(z, S0, R, max_factor: float) -> float:
    """The smallest scalar fading lambda >= 1 of H P H^T under which innovation z is
    typical: z^T (lambda S0 + R)^-1 z = m, m = len(z) (1: already within it).

    With R whitened away (u = R^-1/2 z, A = R^-1/2 S0 R^-1/2 = Q diag(a) Q^T) the NIS
    is sum_i (Q^T u)_i^2 / (lambda a_i + 1), decreasing in lambda; the root is found by
    bisection on log lambda within [1, max_factor]. Where S0 is isotropic (S0 = s I,
    R = r I) it is the trace ratio of the paper's fading factor, eq. 19-21,
    lambda = (|z|^2 / m - r) / s = tr(z z^T - R) / tr(S0). Unlike the trace ratio it
    reads the innovation in the directions P predicts: after a coast P is long along
    the track (the velocity error) and short across it, and an innovation across the
    track of a tenth of the along-track sigma is far outside P while the traces agree
    (road seed 10, 240 s: NIS 36 at a trace ratio of 0.1).

    Parameters
    ----------
    z : the innovation (m).
    S0 : H P- H^T (m x m).
    R : the measurement noise variances (m), or a diagonal matrix (m x m).
    max_factor : ceiling of lambda (>= 1).
    """
    z = np.asarray(z, dtype=float)
    m = z.size
    R = np.asarray(R, dtype=float)
    Rd = R if R.ndim == 1 else np.diag(R)
    if m == 0 or not (np.all(np.isfinite(z)) and np.all(np.isfinite(S0)) and np.all(Rd > 0.0)):
        return 1.0
    w = 1.0 / np.sqrt(Rd)                 # R diagonal (the fixes' R); a full R by its diagonal
    A = np.asarray(S0, dtype=float) * np.outer(w, w)
    a, Q = np.linalg.eigh(0.5 * (A + A.T))
    c2 = (Q.T @ (z * w)) ** 2
    a = np.maximum(a, 0.0)

    def nis(lam: float) -> float:
        return float(np.sum(c2 / (lam * a + 1.0)))

    if nis(1.0) <= m:
        return 1.0
    if nis(max_factor) >= m:
        return float(max_factor)
    lo, hi = 0.0, math.log(max_factor)
    for _ in range(40):                 # |log lambda| to 1e-12 of log(max_factor)
        mid = 0.5 * (lo + hi)
        if nis(math.exp(mid)) > m:
            lo = mid
        else:
            hi = mid
    return math.exp(hi)


def coast_fading(P: np.ndarray, nav: slice, lam: float, att: slice | None = None,
                 att_max_std: float = math.inf) -> float:
    """Fade the navigation block of P (in place) by lambda (fading_factor).

    P <- D P D with D = sqrt(lambda) on the rows and columns of `nav` (attitude,
    velocity, position) and 1 elsewhere: the navigation variances times lambda, their
    cross-covariances with the sensor states times sqrt(lambda), the sensor block kept
    (a congruence: P stays symmetric positive semi-definite). After a coast the
    position is mostly the growth of the attitude and velocity errors, so the whole
    navigation block is opened together, keeping its correlations; the update then
    corrects attitude and velocity from the fix in the proportions the model gives.

    The attitude rows are faded at most to `att_max_std` per axis: D_i =
    min(sqrt(lambda), max(1, att_max_std / sigma_i)). The error state's attitude is a
    small angle (C = (I - [phi x]) C_true); far beyond its linear range the update of a
    position fix turns the heading by tens of degrees one way and back the next
    (docs/derivations/noise-latency-mount.md, "Fading at a coast's end"). An attitude
    sigma already beyond the limit is left as it is. lambda is the one found for the
    whole block: with the attitude held back the NIS after the fade can stay above
    its dimension, and the gate decides as for any fix.

    Parameters
    ----------
    P : the error-state covariance, faded in place.
    nav : the navigation block's indices (StateLayout.span("att", "pos")).
    lam : the fading factor (<= 1: P unchanged).
    att : the attitude indices inside `nav` (None: faded as the rest).
    att_max_std : the attitude sigma [rad] the fading stops at.

    Returns
    -------
    float
        The factor applied (1: P unchanged).
    """
    if not (math.isfinite(lam) and lam > 1.0):
        return 1.0
    r = math.sqrt(lam)
    d = np.ones(P.shape[0])
    d[nav] = r
    if att is not None:
        for i in range(att.start, att.stop):
            s = math.sqrt(max(float(P[i, i]), 0.0))
            if s > 0.0:
                d[i] = min(r, max(1.0, att_max_std / s))
    P *= np.outer(d, d)
    return lam
