"""Rejected GNSS innovations: bad fixes, or a wrong filter?

The innovation gate rejects a fix whose normalised innovation squared is too
large. A single outlier is a bad fix. When fixes keep being rejected, the
rejected innovations themselves tell the two causes apart:

* multipath, a burst of bad fixes: each innovation points its own way; their
  mean is small against their scatter. Keep rejecting.
* the fixes are good and the filter is wrong (its position, velocity or heading
  error beyond what its covariance admits), or the fixes moved as a whole (a
  re-fix to another RTK solution): the innovations agree with each other, a
  common offset (drifting linearly when the velocity or heading is wrong) with
  a scatter of the fix's own noise. Open the navigation covariance and take them.

The test (docs/derivations/innovation-monitor.md): the window of consecutive
rejected innovations, each whitened by its fix's noise (u_k = R_k^(-1/2) z_k, the
fix's own noise units), is fitted with a line in time, u_k = a + b (t_k - t_mean)
+ e_k (a drifting error is still one offset). The mean-to-scatter ratio

    G = n |a|^2 / (sum_k |e_k|^2 / (n - 2))

is F(1, n - 2) distributed, or smaller, when the rejected innovations are
independent with zero mean, whatever their scatter and its shape (exactly F(1,
n - 2) when all of it lies along one direction, F(d, d (n - 2)) when it is
isotropic; outliers on a circle of radius 0.5 m, each in its own direction, stay
below). G beyond the F(1, n - 2) quantile of 1 - alpha: the innovations share a
common offset.

The F test needs the scatter from the window itself (n - 2 degrees of freedom):
with fewer than 5 innovations it cannot decide at a small alpha, which at 1 Hz
GNSS is 5 s. A second test with its own law needs no scatter estimate: the
horizontal directions of the rejected innovations. Under "each points its own
way" (the directions independent and uniform, whatever the magnitudes) the
chance that n directions fit into an arc of w <= pi is exactly

    P(arc <= w) = n (w / 2 pi)^(n - 1),

so the smallest arc w that holds the n observed directions has the p-value
n (w / 2 pi)^(n - 1); below alpha the innovations point one way: a common
offset (decided from 3 innovations on: a 0.3 m step with 1 cm noise fits into
about 3 deg). Each test has false-alarm probability alpha under its null; a
verdict is consistent when either test is (at most 2 alpha per window). The
decisions depend on the number of innovations, not on their rate.
Pure numerics; the navigator decides what to do with the answer.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import f as _f_dist

from canav.nav.validate import require


@dataclass(frozen=True)
class InnovationMonitorConfig:
    """Tunables of the rejected-innovation test."""

    alpha: float = 1e-4          # false-alarm probability of one test on zero-mean rejections
    min_count: int = 5           # rejections before the first F test (4 at least)
    max_count: int = 10          # the window keeps the latest rejections ...
    window: float = 12.0         # ... of at most this many seconds (a staleness bound: 10 fixes at 1 Hz)
    direction_test: bool = True  # the direction test from 3 rejections on (module doc)

    def __post_init__(self) -> None:
        require(self, positive=("window",), at_least_one=("min_count", "max_count"))
        if not 0.0 < self.alpha < 1.0:
            raise ValueError(f"alpha: expected a probability in (0, 1), got {self.alpha!r}")
        if self.min_count < 4 or self.max_count < self.min_count:
            raise ValueError(f"min_count: expected 4 <= min_count <= max_count, got {self.min_count!r}"
                             f" and {self.max_count!r}")


@dataclass(frozen=True)
class Verdict:
    """The result of one test on the window of rejected innovations.

    consistent  the innovations share a common offset (the filter or the fixes moved)
    g, limit    the mean-to-scatter ratio G and its critical value for n
    n, d        innovations in the window and their dimension
    offset      the fitted offset at the latest rejection [m], in the innovations' axes
    rate        the fitted drift of the offset [m/s]
    scatter     RMS of the residuals around the line, in units of the fix noise
    p_direction p-value of the horizontal directions under independent uniform
                directions (NaN when not tested)
    rate_std    1-sigma of `rate` from the fix noise alone [m/s] (NaN: not fitted)
    """

    consistent: bool
    g: float
    limit: float
    n: int
    d: int
    offset: np.ndarray
    rate: np.ndarray
    scatter: float
    p_direction: float = math.nan
    rate_std: np.ndarray | None = None


_LIMITS: dict = {}


def g_limit(alpha: float, n: int) -> float:
    """Critical value of the mean-to-scatter ratio G of n innovations: the
    1 - alpha quantile of F(1, n - 2) (infinite below 4 innovations)."""
    key = (alpha, n)
    v = _LIMITS.get(key)
    if v is None:
        v = math.inf if n < 4 else float(_f_dist.ppf(1.0 - alpha, 1, n - 2))
        _LIMITS[key] = v
    return v


def direction_p_value(z) -> float:
    """p-value of the horizontal directions of innovations z (n x d, NE first)
    under "independent directions, each uniform": n (w / 2 pi)^(n - 1) with w
    the smallest arc that holds them all (1 when w > pi or n < 2)."""
    z = np.asarray(z, dtype=float)
    n = z.shape[0]
    if n < 2:
        return 1.0
    a = np.sort(np.arctan2(z[:, 1], z[:, 0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2.0 * math.pi]))
    w = 2.0 * math.pi - float(gaps.max())          # the arc outside the largest gap
    if w > math.pi:
        return 1.0
    return min(1.0, n * (w / (2.0 * math.pi)) ** (n - 1))


def consistency_test(t, z, r, alpha: float, direction: bool = False, f_test: bool = True) -> Verdict:
    """Whether innovations z (n x d, metres) at times t (n) with fix noise
    variances r (n x d, the diagonal of R) share a common offset (module doc):
    the F test (with `f_test`, from 4 innovations on) and, with `direction`,
    the direction test of the horizontal components (from 2 on)."""
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    s = np.sqrt(np.asarray(r, dtype=float))
    n, d = z.shape
    u = z / s                                            # the fix's own noise units
    tau = t - t.mean()
    a = u.mean(axis=0)
    stt = float(tau @ tau)
    b = (tau @ (u - a)) / stt if stt > 0.0 else np.zeros(d)
    e = u - a - np.outer(tau, b)
    lim = g_limit(alpha, n)
    s_ref = s.mean(axis=0)                               # back to metres with the window's mean sigma
    offset = (a + b * (t[-1] - t.mean())) * s_ref
    rate = b * s_ref
    rate_std = s_ref / math.sqrt(stt) if stt > 0.0 else np.full(d, math.nan)
    p_dir = direction_p_value(z) if direction and d >= 2 else math.nan
    by_direction = bool(p_dir < alpha)
    if n < 4:                                            # too few for the F test; the line is fitted
        return Verdict(by_direction, math.nan, lim, n, d, offset, rate, math.nan, p_dir, rate_std)
    rss = float(np.sum(e * e)) / (n - 2)
    scatter = math.sqrt(rss / d)
    aa = float(a @ a)
    if rss > 0.0:
        g = n * aa / rss
    else:
        g = math.inf if aa > 0.0 else 0.0                # a perfectly straight line
    return Verdict(bool(f_test and g > lim) or by_direction, g, lim, n, d, offset, rate, scatter, p_dir,
                   rate_std)


def burst_likelier(z, S, M) -> bool:
    """Whether innovation z (d) is likelier one more of a burst than a good fix.

    A good fix's innovation is N(0, S), S = H P H^T + R. A burst's outlier adds
    its own scatter; the window's rejected innovations are a sample of it: their
    second moment M (d x d, about zero, `InnovationMonitor.second_moment`). The
    outlier is taken as N(0, S + M), never narrower than a good fix. With equal
    priors the burst is likelier when

        z^T S^-1 z + ln det S  >  z^T (S + M)^-1 z + ln det (S + M)

    (docs/derivations/innovation-monitor.md, "A fix that passes during a run").
    A fix at z = 0 is always likelier good; the larger S is against M, the
    nearer its NIS must be to 0. False when S or S + M is not positive definite."""
    z = np.asarray(z, dtype=float).reshape(-1)
    S = np.asarray(S, dtype=float)
    B = S + np.asarray(M, dtype=float)
    try:
        Lg = np.linalg.cholesky(S)
        Lb = np.linalg.cholesky(B)
    except np.linalg.LinAlgError:
        return False
    ug = np.linalg.solve(Lg, z)
    ub = np.linalg.solve(Lb, z)
    good = float(ug @ ug) + 2.0 * float(np.sum(np.log(np.diag(Lg))))
    bad = float(ub @ ub) + 2.0 * float(np.sum(np.log(np.diag(Lb))))
    return bool(good > bad)


class InnovationMonitor:
    """The window of consecutive rejected position innovations and its test.

    `rejected(t, z, r)` after every rejected fix returns the Verdict once the
    window holds 3 rejections (min_count without the direction test; None
    before); the F test joins from min_count on. `passed(t, z, r)` tests a fix
    the gate let through together with the window. `accepted()` after a fix
    the gate let through, or after the filter acted on a consistent verdict,
    empties the window. Innovations of another dimension than the window's
    (a fix without height among fixes with height) restart it."""

    def __init__(self, cfg: InnovationMonitorConfig | None = None) -> None:
        self.cfg = cfg or InnovationMonitorConfig()
        self._win: deque = deque()
        self.tests = 0
        self.consistent = 0

    def __len__(self) -> int:
        return len(self._win)

    def accepted(self) -> None:
        self._win.clear()

    reset = accepted

    def shift_time(self, dt: float) -> None:
        """The time references moved by dt (the receive clock was re-based)."""
        self._win = deque((t + dt, z, r) for t, z, r in self._win)

    def second_moment(self, d: int, skip_last: bool = False) -> np.ndarray | None:
        """Mean of z z^T over the window's innovations (d x d, about zero), without
        the latest with `skip_last` (the fix being judged, which `passed` put in);
        None when no innovation is left or they are of another dimension."""
        w = list(self._win)[:-1] if skip_last else list(self._win)
        if not w or w[-1][1].size != d:
            return None
        Z = np.array([z for _, z, _ in w])
        return Z.T @ Z / Z.shape[0]

    def burst_member(self, z, S) -> bool:
        """After `passed` (which put the fix in the window): whether the fix, innovation
        z with covariance S = H P H^T + R, is likelier one more of the window's
        rejections than a good fix (burst_likelier, the window's second moment
        without it)."""
        z = np.asarray(z, dtype=float).reshape(-1)
        M = self.second_moment(z.size, skip_last=True)
        return M is not None and burst_likelier(z, S, M)

    def passed(self, t: float, z, r) -> Verdict | None:
        """A fix the gate let through while the window holds rejections (at
        least 2): the verdict on the window with this innovation in it. A
        covariance grown between slow fixes lets a shifted fix pass the gate;
        taken as an ordinary update it would turn the offset into a velocity
        error and end the run the test needs. The caller reacquires on a
        consistent verdict and then, as on any taken fix, calls `accepted`."""
        if len(self._win) < 2:
            return None
        return self.rejected(t, z, r)

    def rejected(self, t: float, z, r) -> Verdict | None:
        c = self.cfg
        z = np.asarray(z, dtype=float).reshape(-1)
        r = np.broadcast_to(np.asarray(r, dtype=float), z.shape).copy()
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(r)) and np.all(r > 0.0) and math.isfinite(t)):
            return None
        w = self._win
        if w and (w[-1][1].size != z.size or t <= w[-1][0]):
            w.clear()
        w.append((float(t), z, r))
        while len(w) > c.max_count or (w and w[0][0] < t - c.window):
            w.popleft()
        if len(w) < (min(3, c.min_count) if c.direction_test else max(c.min_count, 4)):
            return None
        self.tests += 1
        ts, zs, rs = zip(*w)
        v = consistency_test(ts, np.array(zs), np.array(rs), c.alpha, c.direction_test,
                             f_test=len(w) >= max(c.min_count, 4))
        if v.consistent:
            self.consistent += 1
        return v
