"""The 12-state GNSS dynamic-model filter with adaptive fading (Geng et al. 2007,
eq. 7-33).

State (eq. 9): position, velocity, acceleration and jerk of the GNSS antenna,
x = [L, lambda, h, v_N, v_E, v_U, a_N, a_E, a_U, k_N, k_E, k_U]. Internally
the position is kept as a metric offset from an origin that follows the
vehicle (re-centred whenever the offset exceeds `recentre_distance`), and
the vertical axis points down (NED):

    x_int = [n, e, d, v_N, v_E, v_D, a_N, a_E, a_D, k_N, k_E, k_D],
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
from canav.samples import GnssFix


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
    per-axis matrix and a per-axis scale: M[3i+j, 3k+l] = m1[i, k] diag3[j] d_jl."""
    d = np.diag(np.asarray(diag3, dtype=float))
    return (m1[:, None, :, None] * d[None, :, None, :]).reshape(12, 12)   # == np.kron(m1, d)


# Per-axis view of the 12-state order [p(3), v(3), a(3), k(3)]: axis j owns the
# states (j, 3 + j, 6 + j, 9 + j). The model is block diagonal per axis (Phi and Q
# are kron(m1, diag)), so while P has no cross-axis terms and R is diagonal the
# filter is three independent 4-state chains, updated together as (3, 4, 4) stacks.
_AXIS_IDX = np.arange(12).reshape(4, 3).T              # (3, 4)
_AXIS_R = _AXIS_IDX[:, :, None]
_AXIS_C = _AXIS_IDX[:, None, :]
_CROSS_AXIS = np.ones((12, 12), dtype=bool)
_CROSS_AXIS[_AXIS_R, _AXIS_C] = False                  # True where two different axes meet
_EYE4 = np.eye(4)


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
        self.x = np.zeros(12)
        self.P = np.eye(12)
        self.lat0 = self.lon0 = self.h0 = math.nan
        self.height_known = False
        self.flags = GnssFilterFlag.NONE
        self.fading_factor = 1.0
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
        self.x = np.zeros(12)
        p = np.zeros((12, 12))
        p[0:3, 0:3] = r
        if not self.height_known:
            p[2, :] = p[:, 2] = 0.0
            p[2, 2] = cfg.no_height_std**2
        p[3:6, 3:6] = np.eye(3) * cfg.init_vel_std**2
        p[6:9, 6:9] = np.eye(3) * cfg.init_acc_std**2
        p[9:12, 9:12] = np.eye(3) * cfg.init_jerk_std**2
        self.P = p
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
        if not (math.isfinite(t) and math.isfinite(fix.lat) and math.isfinite(fix.lon)
                and abs(fix.lat) <= math.pi / 2 and np.isfinite(r_full).all()
                and (r_full.diagonal() > 0.0).all()):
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
            self.h0 = float(fix.height) - (-self.x[2])
            self.height_known = True
        h_meas = float(fix.height) if h_ok else self.h0 - self.x[2]
        z_full = earth.geodetic_difference_ned(fix.lat, fix.lon, h_meas, self.lat0, self.lon0, self.h0)
        idx = np.array([0, 1, 2]) if h_ok else np.array([0, 1])
        if not h_ok:
            self.flags |= GnssFilterFlag.NO_HEIGHT
        if not (r_full[0, 1] or r_full[0, 2] or r_full[1, 2]) and not self.P[_CROSS_AXIS].any():
            # no cross-axis terms: three independent 4-state chains (same values)
            s, s_i, nu, S, A, B, nis = self._update_axes(dt, z_full, r_full, len(idx))
        else:
            s, s_i, nu, S, A, B, nis = self._update_full(dt, z_full, r_full, idx)
        self.t = t
        self.fading_factor = s
        self.fading_terms = s_i
        if s > 1.0:
            self.flags |= GnssFilterFlag.FADING
        self.innovation = nu
        self.innovation_cov = S
        self.A, self.B = A, B
        self.nis = nis
        self.nis_dof = len(idx)
        self.n_updates += 1
        self._cap_unobserved()
        self._recentre()

    def _model(self, dt: float) -> tuple:
        """(dt, Phi 4x4, Q 4x4 for q = 1, per-axis Q (3, 4, 4)), cached for the last dt."""
        c = self._model_cache
        if c is None or c[0] != dt:
            q1 = process_noise_1d(dt, 1.0)
            c = (dt, transition_1d(dt), q1, q1[None, :, :] * self._q_axes[:, None, None])
            self._model_cache = c
        return c

    def _update_axes(self, dt: float, z_full: np.ndarray, r_full: np.ndarray, m: int) -> tuple:
        """Predict and update with P block diagonal per axis and R diagonal: the
        equations of _update_full on each axis' (p, v, a, k) chain; the first m
        axes are measured."""
        cfg = self.cfg
        _, phi, _, qa = self._model(dt)
        x_pred = self.x[_AXIS_IDX] @ phi.T                     # eq. 12, (3, 4)
        ppp = phi @ self.P[_AXIS_R, _AXIS_C] @ phi.T           # Phi P Phi^T, (3, 4, 4)
        rd = [float(r_full[j, j]) for j in range(m)]
        nu = [float(z_full[j]) - float(x_pred[j, 0]) for j in range(m)]   # eq. 19
        a_d = [float(ppp[j, 0, 0]) for j in range(m)]          # eq. 25 (diagonal)
        b_d = [float(qa[j, 0, 0]) + rd[j] for j in range(m)]   # eq. 26 (diagonal)
        if cfg.adaptive:
            eps = self._eps1
            s_i = [nu[j] * nu[j] / (a_d[j] * eps) - b_d[j] / a_d[j] if a_d[j] > 0.0 else -math.inf
                   for j in range(m)]                          # eq. 32
            s = min(max(1.0, max(s_i)), cfg.fading_max)        # eq. 33
        else:
            s, s_i = 1.0, [0.0] * m
        p_pred = s * ppp + qa                                  # eq. 20 (eq. 13 when s = 1)
        sd = [float(p_pred[j, 0, 0]) + rd[j] for j in range(m)]   # eq. 27: J_k = s A_k + B_k
        K = np.zeros((3, 4))
        rk = np.zeros((3, 4))
        for j in range(m):
            K[j] = p_pred[j, 0, :] / sd[j]                     # eq. 14
            rk[j] = K[j] * rd[j]
        x_new = x_pred + K * np.array(nu + [0.0] * (3 - m))[:, None]   # eq. 15
        ikh = _EYE4 - K[:, :, None] * _EYE4[0][None, None, :]
        # eq. 16 in Joseph form (same value, keeps P symmetric positive definite)
        pa = ikh @ p_pred @ ikh.transpose(0, 2, 1) + rk[:, :, None] * K[:, None, :]
        P = np.zeros((12, 12))
        P[_AXIS_R, _AXIS_C] = pa
        self.P = 0.5 * (P + P.T)
        x = np.empty(12)
        x[_AXIS_IDX] = x_new
        self.x = x
        nis = 0.0
        for j in range(m):
            nis += nu[j] * (nu[j] / sd[j])                     # eq. 22-23
        return (s, np.array(s_i), np.array(nu), np.diag(sd), np.diag(a_d), np.diag(b_d), nis)

    def _update_full(self, dt: float, z_full: np.ndarray, r_full: np.ndarray, idx: np.ndarray) -> tuple:
        """Predict and update in the full 12-state form (any P and R)."""
        cfg = self.cfg
        z = z_full[idx]
        r = r_full[np.ix_(idx, idx)]
        H = np.zeros((len(idx), 12))                    # eq. 11: H = [I 0 0 0]
        H[np.arange(len(idx)), idx] = 1.0
        _, phi1, q1, _ = self._model(dt)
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
        ikh = np.eye(12) - K @ H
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
        for ax in range(3):
            iv = 3 + ax
            if self.P[iv, iv] > cfg.init_vel_std**2:
                ids = [3 + ax, 6 + ax, 9 + ax]
                for i in ids:
                    self.P[i, :] = 0.0
                    self.P[:, i] = 0.0
                    self.x[i] = 0.0
                self.P[3 + ax, 3 + ax] = cfg.init_vel_std**2
                self.P[6 + ax, 6 + ax] = cfg.init_acc_std**2
                self.P[9 + ax, 9 + ax] = cfg.init_jerk_std**2
                ip = ax
                if self.P[ip, ip] > cfg.no_height_std**2:
                    self.P[ip, :] = 0.0
                    self.P[:, ip] = 0.0
                    self.P[ip, ip] = cfg.no_height_std**2
                self.flags |= GnssFilterFlag.AXIS_RESET

    def _recentre(self) -> None:
        if math.hypot(self.x[0], self.x[1]) > self.cfg.recentre_distance:
            lat, lon, h = earth.offset_geodetic(self.lat0, self.lon0, self.h0, self.x[0:3])
            self.lat0, self.lon0, self.h0 = lat, lon, h
            self.x[0:3] = 0.0   # a constant shift: the covariance is unchanged

    # -------------------------------------------------------------- outputs
    @property
    def position(self) -> tuple[float, float, float]:
        """Filtered antenna position (lat, lon, h)."""
        if not self.initialised:
            return math.nan, math.nan, math.nan
        return earth.offset_geodetic(self.lat0, self.lon0, self.h0, self.x[0:3])

    @property
    def position_cov_ned(self) -> np.ndarray:
        return self.P[0:3, 0:3].copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        return self.x[3:6].copy()

    @property
    def velocity_cov(self) -> np.ndarray:
        return self.P[3:6, 3:6].copy()

    @property
    def acceleration_ned(self) -> np.ndarray:
        return self.x[6:9].copy()

    @property
    def acceleration_cov(self) -> np.ndarray:
        return self.P[6:9, 6:9].copy()

    @property
    def jerk_ned(self) -> np.ndarray:
        return self.x[9:12].copy()

    @property
    def speed(self) -> float:
        return math.hypot(self.x[3], self.x[4])

    def velocity_at(self, t: float) -> np.ndarray:
        """Velocity extrapolated from the last fix time to t by the model."""
        dt = t - self.t
        return self.x[3:6] + self.x[6:9] * dt + 0.5 * self.x[9:12] * dt * dt

    def state_paper(self) -> np.ndarray:
        """The state of eq. 9: [L, lambda, h, v_N, v_E, v_U, a_N, a_E, a_U, k_N, k_E, k_U]."""
        return self._paper_form(self.x)

    def predicted(self, t: float) -> np.ndarray:
        """The state of eq. 9 predicted to time t by the model (eq. 12), without
        changing the filter."""
        if not self.initialised:
            return np.full(12, np.nan)
        return self._paper_form(self.transition(t - self.t) @ self.x)

    def _paper_form(self, x: np.ndarray) -> np.ndarray:
        if not self.initialised:
            return np.full(12, np.nan)
        lat, lon, h = earth.offset_geodetic(self.lat0, self.lon0, self.h0, x[0:3])
        up = np.array([1.0, 1.0, -1.0])
        return np.concatenate([[lat, lon, h], x[3:6] * up, x[6:9] * up, x[9:12] * up])

    @property
    def heading(self) -> float:
        """Course of the antenna, psi = atan(v_E / v_N) (eq. 7), in [0, 2 pi)."""
        return attitude.wrap_2pi(math.atan2(self.x[4], self.x[3]))

    @property
    def heading_std(self) -> float:
        vn, ve = self.x[3], self.x[4]
        s2 = vn * vn + ve * ve
        if s2 == 0.0:
            return math.inf
        j = np.array([-ve, vn]) / s2
        return math.sqrt(max(0.0, float(j @ self.P[3:5, 3:5] @ j)))

    @property
    def pitch(self) -> float:
        """theta = atan(v_U / sqrt(v_E^2 + v_N^2)) (eq. 8), v_U = -v_D."""
        return math.atan2(-self.x[5], math.hypot(self.x[3], self.x[4]))

    @property
    def pitch_std(self) -> float:
        vn, ve, vd = self.x[3], self.x[4], self.x[5]
        vh = math.hypot(vn, ve)
        n2 = vh * vh + vd * vd
        if vh == 0.0:
            return math.inf
        # theta = atan2(-vD, vh): d/dvD = -vh/n2, d/dvh = vD/n2, dvh/dvN = vN/vh
        j = np.array([vd * vn / (vh * n2), vd * ve / (vh * n2), -vh / n2])
        return math.sqrt(max(0.0, float(j @ self.P[3:6, 3:6] @ j)))

    def course_to_heading(self, yaw_rate, lever_arm_body, roll: float, pitch: float,
                          yaw_rate_std: float = 0.0, nonslip_from_imu=None,
                          direction: int = 1) -> tuple[float, float]:
        """Vehicle heading from the antenna course, corrected for the lever arm.

        v_ant^n = v_P^n + C_b^n (w x l), l = lever_arm_body - nonslip_from_imu
        (FRD, from the sideslip-free point P to the antenna; P is the IMU when
        nonslip_from_imu is None). For a sideslip-free point the horizontal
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
        vn, ve = float(self.x[3]), float(self.x[4])
        v = math.hypot(vn, ve)
        chi = math.atan2(ve, vn)
        l = np.asarray(lever_arm_body, dtype=float).reshape(3)
        if nonslip_from_imu is not None:
            l = l - np.asarray(nonslip_from_imu, dtype=float).reshape(3)
        c_h = attitude.euler_to_dcm(roll, pitch, 0.0)
        w = np.asarray(yaw_rate, dtype=float)
        # m = C_h (w x l) = -C_h [l x] w; its lateral component m_y moves the course
        dm_dw = -(c_h @ attitude.skew(l))[1]
        if w.ndim == 0:
            w_b = c_h.T @ np.array([0.0, 0.0, float(w)])
            # d m_y / d psi_dot, with w_b = C_h^T (0, 0, psi_dot)
            g_rate = abs(float(dm_dw @ c_h.T[:, 2]))
        else:
            w_b = w.reshape(3)
            g_rate = float(np.linalg.norm(dm_dw))     # yaw_rate_std per body axis
        m = c_h @ np.cross(w_b, l)
        if v == 0.0 or not math.isfinite(v):
            return attitude.wrap_2pi(chi), math.inf
        u = m[1] / v
        if abs(u) >= 1.0:
            return attitude.wrap_2pi(chi), math.inf
        root = math.sqrt(1.0 - u * u)
        delta = math.asin(u)
        if direction < 0:
            psi = chi - (math.pi - delta)   # moving backwards: course = heading + pi (+ correction)
        else:
            psi = chi - delta
        # sigma: psi = chi - asin(m_y / V); chi, V from (v_N, v_E), m_y from the rate
        jchi = np.array([-ve, vn]) / (v * v)
        jv = np.array([vn, ve]) / v
        ddelta_dv = -u / (v * root)
        sgn = -1.0 if direction < 0 else 1.0
        j = jchi - sgn * ddelta_dv * jv
        var = float(j @ self.P[3:5, 3:5] @ j) + (g_rate / (v * root) * yaw_rate_std) ** 2
        return attitude.wrap_2pi(psi), math.sqrt(max(var, 0.0))
