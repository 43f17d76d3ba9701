"""The 12-state GNSS dynamic-model filter with adaptive fading (Geng et al. 2007,
eq. 7-33).

State (eq. 9): position, velocity, acceleration and jerk of the GNSS antenna,
x = [L, lambda, h, v_N, v_E, v_U, a_N, a_E, a_U, k_N, k_E, k_U]. Internally
the position is kept as a metric offset from an origin that follows the
vehicle (re-centred whenever the offset exceeds `recentre_distance`), and
the vertical axis points down (NED):

    x_int = [n, e, d, v_N, v_E, v_D, a_N, a_E, a_D, k_N, k_E, k_D]
          (blocks pos, vel, acc, jerk of canav.nav.state.GNSS),
    n = (L - L0)(R_m + h0),  e = (lambda - lambda0)(R_n + h0) cos L0,  d = -(h - h0).

Then dn/dt = v_N (R_m + h0)/(R_m + h) etc., which is eq. 10
(dL/dt = v_N/R_m, dlambda/dt = v_E/(R_n cos L), dh/dt = v_U) to first order
in |offset|/R, i.e. to a relative 3e-6 at 20 m; the derivation is in
docs/derivations/alignment-and-gnss-filter.md. `state_paper()` returns the
state in the paper's form.

Discretisation: exact transition of the chain p' = v, v' = a, a' = k,
k' = w (white jerk rate w of spectral density q per axis) and its exact
process noise Q. Measurements: the antenna position (eq. 11) with the
per-fix covariance `sigma_ned`, horizontal only when the fix has no height.
Adaptive fading factor s (eq. 17-33) on the propagated covariance.

Pure numerics: no I/O, SI units, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag

import numpy as np
from scipy.stats import chi2

from canav.nav import attitude, earth
from canav.nav.state import GNSS, GNSS_CHAIN, D, E, N
from canav.nav.validate import require
from canav.samples import GnssFix

# named states (canav.nav.state.GNSS): blocks and scalar components
_NX = GNSS.n
_POS, _VEL, _ACC, _JERK = GNSS.pos, GNSS.vel, GNSS.acc, GNSS.jerk
_PN, _PE, _PD = GNSS.comp("pos", N), GNSS.comp("pos", E), GNSS.comp("pos", D)
_VN, _VE, _VD = GNSS.comp("vel", N), GNSS.comp("vel", E), GNSS.comp("vel", D)
_MEASURED = {True: np.array([_PN, _PE, _PD]), False: np.array([_PN, _PE])}   # with / without height
for _a in _MEASURED.values():
    _a.setflags(write=False)
# per axis: (vel, acc, jerk, pos) indices, for the cap of an unobserved axis
_CAP_AXES = tuple((GNSS.comp("vel", ax), GNSS.comp("acc", ax), GNSS.comp("jerk", ax), GNSS.comp("pos", ax))
                  for ax in (N, E, D))


class GnssFilterFlag(IntFlag):
    """What happened at the last `update`."""

    NONE = 0
    INITIALISED = 1 << 0    # (re-)initialised from this fix
    TIME_JUMP = 1 << 1      # t_meas not after the previous fix: re-initialised
    GAP = 1 << 2            # more than max_dt since the previous fix: re-initialised
    NO_HEIGHT = 1 << 3      # fix without height: horizontal update only
    BAD_FIX = 1 << 4        # non-finite or out-of-range fix or sigma: ignored
    FADING = 1 << 5         # fading factor s > 1 at this epoch (eq. 33)
    AXIS_RESET = 1 << 6     # an unobserved axis' covariance hit its cap: axis reset


@dataclass
class GnssFilterConfig:
    """Tunables of the 12-state filter (defaults for a tractor at <= 5 m/s)."""

    jerk_rate_psd_h: float = 0.1     # q [m^2/s^7], white jerk rate, north and east
    jerk_rate_psd_v: float = 0.01    # q [m^2/s^7], vertical
    init_vel_std: float = 5.0        # m/s, prior of velocity at (re-)initialisation
    init_acc_std: float = 2.0        # m/s^2
    init_jerk_std: float = 2.0       # m/s^3
    no_height_std: float = 100.0     # m, prior of height when the first fix has none
    adaptive: bool = True            # adaptive fading factor (eq. 17-33); off: plain KF
    fading_confidence: float = 0.99  # chi-square confidence of the eps(i) thresholds (eq. 31)
    fading_max: float = 1.0e3        # upper limit on s (beyond the paper; inf = none)
    max_dt: float = 2.0              # s; a larger gap between fixes re-initialises
    recentre_distance: float = 20.0  # m; origin of the metric offsets follows the vehicle

    def __post_init__(self) -> None:
        require(self, positive=("jerk_rate_psd_h", "jerk_rate_psd_v", "init_vel_std", "init_acc_std",
                                "init_jerk_std", "no_height_std", "max_dt", "recentre_distance"))
        if not 0.0 < self.fading_confidence < 1.0:
            raise ValueError(f"fading_confidence: expected a number in (0, 1), got {self.fading_confidence!r}")
        if not self.fading_max >= 1.0:     # inf allowed (no limit)
            raise ValueError(f"fading_max: expected a number >= 1 (inf: no limit), got {self.fading_max!r}")


def transition_1d(dt: float) -> np.ndarray:
    """Exact transition of one axis (p, v, a, k) for dt: exp(F dt), F nilpotent."""
    t = dt
    return np.array([
        [1.0, t, t * t / 2.0, t**3 / 6.0],
        [0.0, 1.0, t, t * t / 2.0],
        [0.0, 0.0, 1.0, t],
        [0.0, 0.0, 0.0, 1.0],
    ])


def process_noise_1d(dt: float, q: float) -> np.ndarray:
    """Exact discrete process noise of one axis for white jerk rate of PSD q:
    Q = q int_0^dt phi(s) G G^T phi(s)^T ds with G = (0, 0, 0, 1),
    phi(s) G = (s^3/6, s^2/2, s, 1)."""
    t = dt
    return q * np.array([
        [t**7 / 252.0, t**6 / 72.0, t**5 / 30.0, t**4 / 24.0],
        [t**6 / 72.0, t**5 / 20.0, t**4 / 8.0, t**3 / 6.0],
        [t**5 / 30.0, t**4 / 8.0, t**3 / 3.0, t**2 / 2.0],
        [t**4 / 24.0, t**3 / 6.0, t**2 / 2.0, t],
    ])


def _expand(m1: np.ndarray, diag3: np.ndarray) -> np.ndarray:
    """12x12 matrix of the state order [p(3), v(3), a(3), k(3)] from a 4x4
    per-axis matrix and a per-axis scale: M[3i+j, 3k+l] = m1[i, k] diag3[j] d_jl
    (the layout GNSS is chain-major: block i of GNSS_CHAIN, axis j at 3i + j)."""
    d = np.diag(np.asarray(diag3, dtype=float))
    return (m1[:, None, :, None] * d[None, :, None, :]).reshape(_NX, _NX)   # == np.kron(m1, d)


# Per-axis view of the 12-state order [p(3), v(3), a(3), k(3)]: axis j owns the
# states (pos j, vel j, acc j, jerk j). The model is block diagonal per axis (Phi and Q
# are kron(m1, diag)), so while P has no cross-axis terms and R is diagonal the
# filter is three independent 4-state chains, updated together as (3, 4, 4) stacks.
_AXIS_IDX = np.array([[GNSS.comp(b, j) for b in GNSS_CHAIN] for j in (N, E, D)])   # (3, 4)
if not all(GNSS.comp(b, j) == 3 * i + j for i, b in enumerate(GNSS_CHAIN) for j in (N, E, D)):
    raise ImportError("_expand assumes the chain-major GNSS layout")
_AXIS_R = _AXIS_IDX[:, :, None]
_AXIS_C = _AXIS_IDX[:, None, :]
_CROSS_AXIS = np.ones((_NX, _NX), dtype=bool)
_CROSS_AXIS[_AXIS_R, _AXIS_C] = False                  # True where two different axes meet
# flat positions of the per-axis entries, in the order (chain i, axis j, chain k)
_AXIS_FLAT = np.array([_AXIS_IDX[j, i] * _NX + _AXIS_IDX[j, k]
                       for i in range(len(GNSS_CHAIN)) for j in (N, E, D) for k in range(len(GNSS_CHAIN))])


def fading_factor(nu: np.ndarray, a_mat: np.ndarray, b_mat: np.ndarray,
                  eps) -> tuple[float, np.ndarray]:
    """Adaptive fading factor s (eq. 32-33) and the per-component s(i).

    nu   innovation (m,), eq. 19
    a_mat  A_k = H Phi P Phi^T H^T (eq. 25), b_mat  B_k = H Q H^T + R (eq. 26)
    eps  chi-square(1) threshold eps(i), scalar or (m,)
    s(i) = nu_i^2 / (A_ii eps(i)) - B_ii / A_ii   (eq. 32), s = max{1, s(i)} (eq. 33).
    Components with A_ii <= 0 carry no propagated uncertainty and are skipped.
    """
    nu = np.asarray(nu, dtype=float).reshape(-1)
    a = np.diag(np.asarray(a_mat, dtype=float)).copy()
    b = np.diag(np.asarray(b_mat, dtype=float)).copy()
    e = np.broadcast_to(np.asarray(eps, dtype=float), nu.shape)
    s_i = np.full(nu.shape, -np.inf)
    ok = a > 0.0
    s_i[ok] = nu[ok] ** 2 / (a[ok] * e[ok]) - b[ok] / a[ok]   # eq. 32
    s = max(1.0, float(np.max(s_i))) if s_i.size else 1.0     # eq. 33
    return s, s_i


def _sigma_to_cov(sigma_ned) -> np.ndarray:
    s = np.asarray(sigma_ned, dtype=float)
    if s.shape == (3,):
        return np.diag(s * s)
    if s.shape == (3, 3):
        return 0.5 * (s + s.T)
    raise ValueError(f"sigma_ned must be (3,) standard deviations or a (3,3) covariance, got {s.shape}")


class GnssDynamicFilter:
    """12-state position/velocity/acceleration/jerk filter of the antenna with
    the adaptive fading factor of eq. 17-33.

    update(fix, sigma_ned): predict to fix.t_meas and update with its position.
    sigma_ned: (3,) 1-sigma of the fix in N, E, D [m] or its (3,3) covariance.
    """

    def __init__(self, cfg: GnssFilterConfig | None = None):
        self.cfg = cfg or GnssFilterConfig()
        self.initialised = False
        self.t = math.nan
        self.x = np.zeros(_NX)
        self.P = np.eye(_NX)
        self.lat0 = self.lon0 = self.h0 = math.nan
        self.height_known = False
        self.flags = GnssFilterFlag.NONE
        self.fading_factor = 1.0
        self._lazy = None                 # the diagnostics below as floats, until read
        self.fading_terms = np.zeros(0)   # s(i) of eq. 32 at the last update
        self.innovation = np.zeros(0)     # nu_k (eq. 19)
        self.innovation_cov = np.zeros((0, 0))  # H P_k/k-1 H^T + R with the faded P
        self.A = np.zeros((0, 0))         # eq. 25
        self.B = np.zeros((0, 0))         # eq. 26
        self.nis = math.nan               # nu^T (H P H^T + R)^-1 nu (eq. 22-23)
        self.nis_dof = 0
        self.n_updates = 0
        self.n_resets = 0
        m = np.array([self.cfg.jerk_rate_psd_h, self.cfg.jerk_rate_psd_h, self.cfg.jerk_rate_psd_v])
        self._q_axes = m
        self._eps1 = float(chi2.ppf(self.cfg.fading_confidence, 1))
        self._model_cache = None
        self._float_cache = None
        self._q_axes_f = tuple(float(v) for v in m)

    # ------------------------------------------------ diagnostics of the last update
    def _materialise(self) -> None:
        lazy = self._lazy
        if lazy is not None:
            self._lazy = None
            s_i, nu, sd, a_d, b_d = lazy
            self._fading_terms = np.array(s_i)
            self._innovation = np.array(nu)
            self._innovation_cov = np.diag(sd)
            self._A = np.diag(a_d)
            self._B = np.diag(b_d)

    def _diag_property(name: str, doc: str):  # noqa: N805 (class-body helper)
        key = "_" + name

        def get(self):
            self._materialise()
            return getattr(self, key)

        def put(self, value):
            self._materialise()
            setattr(self, key, value)

        return property(get, put, doc=doc)

    fading_terms = _diag_property("fading_terms", "s(i) of eq. 32 at the last update")
    innovation = _diag_property("innovation", "nu_k (eq. 19) of the last update")
    innovation_cov = _diag_property("innovation_cov", "H P_k/k-1 H^T + R with the faded P (eq. 27)")
    A = _diag_property("A", "A_k of eq. 25 at the last update")
    B = _diag_property("B", "B_k of eq. 26 at the last update")
    del _diag_property

    # ---------------------------------------------------------------- model
    def transition(self, dt: float) -> np.ndarray:
        """Phi_k/k-1 (12x12) of the state order [p, v, a, k] x [N, E, D]."""
        return _expand(transition_1d(dt), np.ones(3))

    def process_noise(self, dt: float) -> np.ndarray:
        """Q_k-1 (12x12)."""
        return _expand(process_noise_1d(dt, 1.0), self._q_axes)

    # -------------------------------------------------------------- updates
    def reset(self) -> None:
        self.initialised = False
        self.t = math.nan

    def _initialise(self, fix: GnssFix, r: np.ndarray, t: float) -> None:
        cfg = self.cfg
        self.lat0, self.lon0 = float(fix.lat), float(fix.lon)
        self.height_known = fix.height is not None
        self.h0 = float(fix.height) if fix.height is not None else 0.0
        self.x = np.zeros(_NX)
        P = np.zeros((_NX, _NX))
        P[_POS, _POS] = r
        if not self.height_known:
            P[_PD, :] = P[:, _PD] = 0.0
            P[_PD, _PD] = cfg.no_height_std**2
        P[_VEL, _VEL] = np.eye(3) * cfg.init_vel_std**2
        P[_ACC, _ACC] = np.eye(3) * cfg.init_acc_std**2
        P[_JERK, _JERK] = np.eye(3) * cfg.init_jerk_std**2
        self.P = P
        self.t = t
        self.initialised = True
        self.fading_factor = 1.0
        self.n_resets += 1
        self.flags |= GnssFilterFlag.INITIALISED

    def update(self, fix: GnssFix, sigma_ned: np.ndarray) -> None:
        cfg = self.cfg
        self.flags = GnssFilterFlag.NONE
        t = float(fix.t_meas if fix.t_meas is not None else fix.t)
        try:
            r_full = _sigma_to_cov(sigma_ned)
        except ValueError:
            self.flags |= GnssFilterFlag.BAD_FIX
            return
        h_ok = fix.height is not None and math.isfinite(float(fix.height))
        rv = r_full.ravel().tolist()          # the covariance's entries as floats, row major
        if not (math.isfinite(t) and math.isfinite(fix.lat) and math.isfinite(fix.lon)
                and abs(fix.lat) <= math.pi / 2 and all(map(math.isfinite, rv))
                and rv[0] > 0.0 and rv[4] > 0.0 and rv[8] > 0.0):
            self.flags |= GnssFilterFlag.BAD_FIX
            return
        if fix.height is not None and not h_ok:
            self.flags |= GnssFilterFlag.BAD_FIX
            return
        if not self.initialised:
            self._initialise(fix, r_full, t)
            return
        dt = t - self.t
        if dt <= 0.0:
            self.flags |= GnssFilterFlag.TIME_JUMP
            self._initialise(fix, r_full, t)
            return
        if dt > cfg.max_dt:
            self.flags |= GnssFilterFlag.GAP
            self._initialise(fix, r_full, t)
            return

        if h_ok and not self.height_known:
            # first height: move the vertical origin onto it (d offset keeps its meaning)
            self.h0 = float(fix.height) - (-self.x[_PD])
            self.height_known = True
        h_meas = float(fix.height) if h_ok else self.h0 - self.x[_PD]
        z_full = earth.geodetic_difference_ned(fix.lat, fix.lon, h_meas, self.lat0, self.lon0, self.h0)
        idx = _MEASURED[h_ok]                                    # the measured states
        if not h_ok:
            self.flags |= GnssFilterFlag.NO_HEIGHT
        if not (rv[1] or rv[2] or rv[5]) and not self.P[_CROSS_AXIS].any():      # R_NE, R_ND, R_ED
            # no cross-axis terms: three independent 4-state chains (same values)
            s, nis, lazy = self._update_axes(dt, z_full, r_full, len(idx))
            self._lazy = lazy
        else:
            s, s_i, nu, S, A, B, nis = self._update_full(dt, z_full, r_full, idx)
            self.fading_terms = s_i
            self.innovation = nu
            self.innovation_cov = S
            self.A, self.B = A, B
        self.t = t
        self.fading_factor = s
        if s > 1.0:
            self.flags |= GnssFilterFlag.FADING
        self.nis = nis
        self.nis_dof = len(idx)
        self.n_updates += 1
        self._cap_unobserved()
        self._recentre()

    def _model(self, dt: float) -> tuple:
        """(dt, Phi 4x4, Q 4x4 for q = 1), cached for the last dt (12-state form)."""
        c = self._model_cache
        if c is None or c[0] != dt:
            c = (dt, transition_1d(dt), process_noise_1d(dt, 1.0))
            self._model_cache = c
        return c

    def _model_floats(self, dt: float) -> tuple:
        """Phi's entries (t, t^2/2, t^3/6) and each axis' Q as 4x4 nested tuples,
        the same arithmetic as transition_1d and process_noise_1d (q scaled last);
        cached for the last dt."""
        c = self._float_cache
        if c is not None and c[0] == dt:
            return c[1]
        t = dt
        t2, t3, t4, t5, t6, t7 = t**2, t**3, t**4, t**5, t**6, t**7
        u00, u01, u02, u03 = t7 / 252.0, t6 / 72.0, t5 / 30.0, t4 / 24.0
        u11, u12, u13, u22, u23 = t5 / 20.0, t4 / 8.0, t3 / 6.0, t3 / 3.0, t2 / 2.0
        qs = []
        done = {}
        for qa in self._q_axes_f:
            q = done.get(qa)
            if q is None:
                a00, a01, a02, a03 = u00 * qa, u01 * qa, u02 * qa, u03 * qa
                a11, a12, a13, a22, a23, a33 = u11 * qa, u12 * qa, u13 * qa, u22 * qa, u23 * qa, t * qa
                q = done[qa] = ((a00, a01, a02, a03), (a01, a11, a12, a13), (a02, a12, a22, a23),
                                (a03, a13, a23, a33))
            qs.append(q)
        out = ((t, t * t / 2.0, t**3 / 6.0), qs)
        self._float_cache = (dt, out)
        return out

    def _update_axes(self, dt: float, z_full: np.ndarray, r_full: np.ndarray, m: int) -> tuple:
        """Predict and update with P block diagonal per axis and R diagonal: the
        equations of _update_full on each axis' (p, v, a, k) chain (the first m
        axes measured), in Python floats (a 4x4 numpy product costs more than
        its arithmetic); the zero and unit entries of Phi and I - K H are skipped."""
        cfg = self.cfg
        (f01, f02, f03), qs = self._model_floats(dt)
        f12, f13, f23 = f01, f02, f01
        pas = self.P[_AXIS_R, _AXIS_C].tolist()
        xs = self.x[_AXIS_IDX].tolist()
        xp, pp = [], []
        for j in range(3):
            (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), (p30, p31, p32, p33) = pas[j]
            x0, x1, x2, x3 = xs[j]
            # eq. 12: x = Phi x;  Phi P Phi^T (Phi upper triangular, unit diagonal)
            xp.append((x0 + f01 * x1 + f02 * x2 + f03 * x3, x1 + f12 * x2 + f13 * x3, x2 + f23 * x3, x3))
            M = ((p00 + f01 * p10 + f02 * p20 + f03 * p30, p01 + f01 * p11 + f02 * p21 + f03 * p31,
                  p02 + f01 * p12 + f02 * p22 + f03 * p32, p03 + f01 * p13 + f02 * p23 + f03 * p33),
                 (p10 + f12 * p20 + f13 * p30, p11 + f12 * p21 + f13 * p31,
                  p12 + f12 * p22 + f13 * p32, p13 + f12 * p23 + f13 * p33),
                 (p20 + f23 * p30, p21 + f23 * p31, p22 + f23 * p32, p23 + f23 * p33),
                 (p30, p31, p32, p33))
            pp.append([(m0 + m1 * f01 + m2 * f02 + m3 * f03, m1 + m2 * f12 + m3 * f13, m2 + m3 * f23, m3)
                       for m0, m1, m2, m3 in M])
        rd = [float(r_full[j, j]) for j in range(m)]
        nu = [float(z_full[j]) - xp[j][0] for j in range(m)]   # eq. 19
        a_d = [pp[j][0][0] for j in range(m)]                 # eq. 25 (diagonal)
        b_d = [qs[j][0][0] + rd[j] for j in range(m)]         # eq. 26 (diagonal)
        if cfg.adaptive:
            eps = self._eps1
            s_i = [nu[j] * nu[j] / (a_d[j] * eps) - b_d[j] / a_d[j] if a_d[j] > 0.0 else -math.inf
                   for j in range(m)]                         # eq. 32
            s = min(max(1.0, max(s_i)), cfg.fading_max)       # eq. 33
        else:
            s, s_i = 1.0, [0.0] * m
        out_p, out_x, sd = [], [], []
        for j in range(3):
            p = [(s * u0 + v0, s * u1 + v1, s * u2 + v2, s * u3 + v3)             # eq. 20
                 for (u0, u1, u2, u3), (v0, v1, v2, v3) in zip(pp[j], qs[j])]
            if j >= m:
                out_p.append(p)
                out_x.append(xp[j])
                continue
            r = rd[j]
            sj = p[0][0] + r                                  # eq. 27: J_k = s A_k + B_k
            sd.append(sj)
            K = [p[0][i] / sj for i in range(4)]              # eq. 14
            xj, nj = xp[j], nu[j]
            out_x.append((xj[0] + K[0] * nj, xj[1] + K[1] * nj, xj[2] + K[2] * nj, xj[3] + K[3] * nj))  # eq. 15
            # eq. 16 in Joseph form: (I - K H) P (I - K H)^T + K R K^T, H = e0^T
            i00 = 1.0 - K[0]
            k0, k1, k2, k3 = K
            q0 = p[0]
            L = [[i00 * q0[0], i00 * q0[1], i00 * q0[2], i00 * q0[3]]]
            for a in (1, 2, 3):
                ka, pa_ = K[a], p[a]
                L.append([pa_[0] - ka * q0[0], pa_[1] - ka * q0[1], pa_[2] - ka * q0[2], pa_[3] - ka * q0[3]])
            rows = []
            for a in range(4):
                la0, la1, la2, la3 = L[a]
                rka = K[a] * r
                rows.append([la0 * i00 + rka * k0, la1 - la0 * k1 + rka * k1,
                             la2 - la0 * k2 + rka * k2, la3 - la0 * k3 + rka * k3])
            out_p.append(rows)
        # back to the 12-state order, symmetrised as 0.5 (P + P^T); cross-axis terms stay 0
        vals = []
        for i in range(4):
            for blk in out_p:
                Ni = blk[i]
                vals += (0.5 * (Ni[0] + blk[0][i]), 0.5 * (Ni[1] + blk[1][i]),
                         0.5 * (Ni[2] + blk[2][i]), 0.5 * (Ni[3] + blk[3][i]))
        P = np.zeros(_NX * _NX)
        P[_AXIS_FLAT] = vals
        self.P = P.reshape(_NX, _NX)
        x = np.zeros(_NX)
        x[_AXIS_IDX] = out_x
        self.x = x
        nis = 0.0
        for j in range(m):
            nis += nu[j] * (nu[j] / sd[j])                    # eq. 22-23
        return s, nis, (s_i, nu, sd, a_d, b_d)

    def _update_full(self, dt: float, z_full: np.ndarray, r_full: np.ndarray, idx: np.ndarray) -> tuple:
        """Predict and update in the full 12-state form (any P and R)."""
        cfg = self.cfg
        z = z_full[idx]
        r = r_full[np.ix_(idx, idx)]
        H = np.zeros((len(idx), _NX))                   # eq. 11: H = [I 0 0 0]
        H[np.arange(len(idx)), idx] = 1.0
        _, phi1, q1 = self._model(dt)
        phi = _expand(phi1, np.ones(3))
        q = _expand(q1, self._q_axes)
        x_pred = phi @ self.x                           # eq. 12
        ppp = phi @ self.P @ phi.T
        nu = z - H @ x_pred                             # eq. 19
        A = H @ ppp @ H.T                               # eq. 25
        B = H @ q @ H.T + r                             # eq. 26
        if cfg.adaptive:
            s, s_i = fading_factor(nu, A, B, self._eps1)   # eq. 32-33
            s = min(s, cfg.fading_max)
        else:
            s, s_i = 1.0, np.zeros(len(idx))
        p_pred = s * ppp + q                            # eq. 20 (eq. 13 when s = 1)
        S = H @ p_pred @ H.T + r                        # eq. 27: J_k = s A_k + B_k
        K = np.linalg.solve(S, H @ p_pred).T            # eq. 14
        self.x = x_pred + K @ nu                        # eq. 15
        ikh = np.eye(_NX) - K @ H
        # eq. 16 in Joseph form (same value, keeps P symmetric positive definite)
        P = ikh @ p_pred @ ikh.T + K @ r @ K.T
        self.P = 0.5 * (P + P.T)
        nis = float(nu @ np.linalg.solve(S, nu))        # eq. 22-23
        return s, s_i, nu, S, A, B, nis

    def _cap_unobserved(self) -> None:
        """An axis without measurements (height missing for long) grows as t^7;
        when its velocity variance exceeds the initial prior it is reset to the
        prior, decorrelated from the others (flagged AXIS_RESET)."""
        cfg = self.cfg
        var = self.P.diagonal().tolist()
        for iv, ia, ik, ip in _CAP_AXES:
            if var[iv] > cfg.init_vel_std**2:
                for i in (iv, ia, ik):
                    self.P[i, :] = 0.0
                    self.P[:, i] = 0.0
                    self.x[i] = 0.0
                self.P[iv, iv] = cfg.init_vel_std**2
                self.P[ia, ia] = cfg.init_acc_std**2
                self.P[ik, ik] = cfg.init_jerk_std**2
                if self.P[ip, ip] > cfg.no_height_std**2:
                    self.P[ip, :] = 0.0
                    self.P[:, ip] = 0.0
                    self.P[ip, ip] = cfg.no_height_std**2
                self.flags |= GnssFilterFlag.AXIS_RESET

    def _recentre(self) -> None:
        if math.hypot(self.x[_PN], self.x[_PE]) > self.cfg.recentre_distance:
            lat, lon, h = earth.offset_geodetic(self.lat0, self.lon0, self.h0, self.x[_POS])
            self.lat0, self.lon0, self.h0 = lat, lon, h
            self.x[_POS] = 0.0   # a constant shift: the covariance is unchanged

    # -------------------------------------------------------------- outputs
    @property
    def position(self) -> tuple[float, float, float]:
        """Filtered antenna position (lat, lon, h)."""
        if not self.initialised:
            return math.nan, math.nan, math.nan
        return earth.offset_geodetic(self.lat0, self.lon0, self.h0, self.x[_POS])

    @property
    def position_cov_ned(self) -> np.ndarray:
        return self.P[_POS, _POS].copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        return self.x[_VEL].copy()

    @property
    def velocity_cov(self) -> np.ndarray:
        return self.P[_VEL, _VEL].copy()

    @property
    def acceleration_ned(self) -> np.ndarray:
        return self.x[_ACC].copy()

    @property
    def acceleration_cov(self) -> np.ndarray:
        return self.P[_ACC, _ACC].copy()

    @property
    def jerk_ned(self) -> np.ndarray:
        return self.x[_JERK].copy()

    @property
    def speed(self) -> float:
        return math.hypot(self.x[_VN], self.x[_VE])

    def velocity_at(self, t: float) -> np.ndarray:
        """Velocity extrapolated from the last fix time to t by the model."""
        dt = t - self.t
        return self.x[_VEL] + self.x[_ACC] * dt + 0.5 * self.x[_JERK] * dt * dt

    def state_paper(self) -> np.ndarray:
        """The state of eq. 9: [L, lambda, h, v_N, v_E, v_U, a_N, a_E, a_U, k_N, k_E, k_U]."""
        return self._paper_form(self.x)

    def predicted(self, t: float) -> np.ndarray:
        """The state of eq. 9 predicted to time t by the model (eq. 12), without
        changing the filter."""
        if not self.initialised:
            return np.full(_NX, np.nan)
        return self._paper_form(self.transition(t - self.t) @ self.x)

    def _paper_form(self, x: np.ndarray) -> np.ndarray:
        if not self.initialised:
            return np.full(_NX, np.nan)
        lat, lon, h = earth.offset_geodetic(self.lat0, self.lon0, self.h0, x[_POS])
        up = np.array([1.0, 1.0, -1.0])
        return np.concatenate([[lat, lon, h], x[_VEL] * up, x[_ACC] * up, x[_JERK] * up])

    @property
    def heading(self) -> float:
        """Course of the antenna, psi = atan(v_E / v_N) (eq. 7), in [0, 2 pi)."""
        return attitude.wrap_2pi(math.atan2(self.x[_VE], self.x[_VN]))

    @property
    def heading_std(self) -> float:
        vn, ve = self.x[_VN], self.x[_VE]
        s2 = vn * vn + ve * ve
        if s2 == 0.0:
            return math.inf
        j = np.array([-ve, vn]) / s2
        h = GNSS.part("vel", N, D)
        return math.sqrt(max(0.0, float(j @ self.P[h, h] @ j)))

    @property
    def pitch(self) -> float:
        """theta = atan(v_U / sqrt(v_E^2 + v_N^2)) (eq. 8), v_U = -v_D."""
        return math.atan2(-self.x[_VD], math.hypot(self.x[_VN], self.x[_VE]))

    @property
    def pitch_std(self) -> float:
        vn, ve, vd = self.x[_VN], self.x[_VE], self.x[_VD]
        vh = math.hypot(vn, ve)
        n2 = vh * vh + vd * vd
        if vh == 0.0:
            return math.inf
        # theta = atan2(-vD, vh): d/dvD = -vh/n2, d/dvh = vD/n2, dvh/dvN = vN/vh
        j = np.array([vd * vn / (vh * n2), vd * ve / (vh * n2), -vh / n2])
        return math.sqrt(max(0.0, float(j @ self.P[_VEL, _VEL] @ j)))

    def course_to_heading(self, yaw_rate, imu_to_antenna_b, roll: float, pitch: float,
                          yaw_rate_std: float = 0.0, imu_to_nonslip_b=None,
                          direction: int = 1) -> tuple[float, float]:
        """Vehicle heading from the antenna course, corrected for the lever arm.

        v_ant^n = v_P^n + C_b^n (w x l), l = imu_to_antenna_b - imu_to_nonslip_b
        (FRD, from the sideslip-free point P to the antenna; P is the IMU when
        imu_to_nonslip_b is None). For a sideslip-free point the horizontal
        velocity points along the heading (or against it when direction < 0).
        yaw_rate: the heading rate psi_dot [rad/s] (then w^b = C_n^b (0, 0,
        psi_dot)), or the body rate vector w_nb^b (3,); yaw_rate_std is the
        1-sigma of psi_dot, or of each body-rate component.
        With C_b^n = R_z(psi) C_h, m = C_h (w x l), the lateral condition
        V sin(chi - psi) = m_y gives psi = chi - asin(m_y / V) (forward).
        Returns (heading in [0, 2 pi), 1-sigma) from the velocity covariance
        and yaw_rate_std; (course, inf) when the speed cannot carry the
        correction (|m_y| >= V or zero speed).
        """
        vn, ve = float(self.x[_VN]), float(self.x[_VE])
        v = math.hypot(vn, ve)
        chi = math.atan2(ve, vn)
        l = np.asarray(imu_to_antenna_b, dtype=float).reshape(3)
        if imu_to_nonslip_b is not None:
            l = l - np.asarray(imu_to_nonslip_b, dtype=float).reshape(3)
        lx, ly, lz = float(l[0]), float(l[1]), float(l[2])
        # C_h = euler_to_dcm(roll, pitch, 0): rows (cp, sr sp, cr sp), (0, cr, -sr), (-sp, sr cp, cr cp)
        sr, cr = math.sin(roll), math.cos(roll)
        sp, cp = math.sin(pitch), math.cos(pitch)
        h20, h21, h22 = -sp, sr * cp, cr * cp
        w = np.asarray(yaw_rate, dtype=float)
        # m = C_h (w x l) = -C_h [l x] w; its lateral component m_y moves the course:
        # d m_y / d w = -(row 1 of C_h [l x])
        d0, d1, d2 = -(cr * lz + sr * ly), sr * lx, cr * lx
        if w.ndim == 0:
            wz_ = float(w)
            wx, wy, wz = h20 * wz_, h21 * wz_, h22 * wz_      # w_b = C_h^T (0, 0, psi_dot)
            # d m_y / d psi_dot, with w_b = C_h^T (0, 0, psi_dot)
            g_rate = abs(d0 * h20 + d1 * h21 + d2 * h22)
        else:
            w = w.reshape(3)
            wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
            g_rate = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)   # yaw_rate_std per body axis
        # m_y = row 1 of C_h times w_b x l
        m_y = cr * (wz * lx - wx * lz) - sr * (wx * ly - wy * lx)
        if v == 0.0 or not math.isfinite(v):
            return attitude.wrap_2pi(chi), math.inf
        u = m_y / v
        if abs(u) >= 1.0:
            return attitude.wrap_2pi(chi), math.inf
        root = math.sqrt(1.0 - u * u)
        delta = math.asin(u)
        if direction < 0:
            psi = chi - (math.pi - delta)   # moving backwards: course = heading + pi (+ correction)
        else:
            psi = chi - delta
        # sigma: psi = chi - asin(m_y / V); chi, V from (v_N, v_E), m_y from the rate
        v2 = v * v
        ddelta_dv = -u / (v * root)
        sgn = -1.0 if direction < 0 else 1.0
        k = sgn * ddelta_dv
        j0 = -ve / v2 - k * (vn / v)
        j1 = vn / v2 - k * (ve / v)
        P = self.P
        p33, p34, p43, p44 = float(P[_VN, _VN]), float(P[_VN, _VE]), float(P[_VE, _VN]), float(P[_VE, _VE])
        var = (j0 * p33 + j1 * p43) * j0 + (j0 * p34 + j1 * p44) * j1 \
            + (g_rate / (v * root) * yaw_rate_std) ** 2
        return attitude.wrap_2pi(psi), math.sqrt(max(var, 0.0))
