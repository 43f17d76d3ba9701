"""The 18-state error-state Kalman filter of the paper (eq. 34), written for NED.

Error state (every error is computed minus true, docs/conventions.md), its
blocks named in canav.nav.state.INS_BLOCKS (state order) and addressed by name:

    block              symbol  meaning
    att                phi     attitude error, C_b^n(computed) = (I - [phi x]) C_b^n(true), NED [rad]
    vel                dv      velocity error, NED [m/s]
    pos                dr      position error, NED [m]  (dN = (R_m+h) dL, dE = (R_n+h) cos L dlambda, dD = -dh)
    gyro_bias          eps_b   gyro constant drift (random constant / slow random walk) [rad/s]
    gyro_markov        eps_r   gyro first-order Gauss-Markov error [rad/s]
    accel_bias         nabla   accelerometer bias [m/s^2]
    gyro_scale         s_g     gyro scale-factor errors (optional, NavConfig.gyro_scale_states) [-]
    gyro_misalignment  m_g     yaw rate seen by the x and y gyros (optional, with s_g) [-]
    gnss_bias          b_r     time-correlated GNSS position error (optional, NavConfig.gnss_bias), NED [m]
    latency            dtau    GNSS latency error, estimated minus true delay (optional, NavConfig.latency_state) [s]
    mount              mu      mount residual (pitch, yaw) of the INS body against the vehicle (optional,
                               NavConfig.mount_states) [rad] (docs/derivations/noise-latency-mount.md)
    odo_scale          k       wheel/radar speed scale-factor error [-]

The sensor error states are the residual errors of the *corrected* sensor
output: w_corrected = w_true + eps_b + eps_r + diag(w) s_g + (m_x, m_y, 0) w_z, f_corrected =
f_true + nabla. The continuous model X' = F X + G W is discretised with
Phi = I + F dt + (F dt)^2/2 + (F dt)^3/6 (with the Gauss-Markov block's exact
exp(-dt/tau)) and Q_k = int_0^dt e^(F s) G Q G^T e^(F^T s) ds expanded to fifth
order in dt (exact for the position-velocity-attitude chain's leading terms;
checked against Van Loan's method in the tests). Updates use the Joseph form.
The derivation of F, G and every H is in docs/derivations/ins-filter.md; the
measurement models are in canav.nav.measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from canav.nav import earth
from canav.nav.config import ImuNoiseConfig
from canav.nav.state import D, E, N, StateLayout

_F_CACHE: dict = {}
_EYES: dict = {}


def _eye(n: int) -> np.ndarray:
    e = _EYES.get(n)
    if e is None:
        e = _EYES[n] = np.eye(n)
        e.setflags(write=False)
    return e


def _full_r(r_diag: np.ndarray, m: int) -> np.ndarray:
    """The m x m R of a diagonal given as a vector."""
    R = np.zeros((m, m))
    R.flat[::m + 1] = r_diag
    return R


def _pairs(rows: slice | list, cols: slice | list) -> list[tuple[int, int]]:
    """(row, col) of every entry of a block of F, row-major."""
    r = range(rows.start, rows.stop) if isinstance(rows, slice) else rows
    c = range(cols.start, cols.stop) if isinstance(cols, slice) else cols
    return [(i, j) for i in r for j in c]


def _f_template(L: StateLayout, tau_markov: float, gnss_bias_tau: float):
    """Constant part of F and the (row, col) indices of the variable entries, in
    the order error_dynamics writes their values."""
    last = _F_CACHE.get("last")
    if last is not None and last[0] is L and last[1] == tau_markov and last[2] == gnss_bias_tau:
        return last[3]          # the same layout object as the last call (hashing it costs ~2 us)
    key = (L, tau_markov, gnss_bias_tau)
    hit = _F_CACHE.get(key)
    if hit is None:
        n = L.n
        F0 = np.zeros((n, n))
        F0[L.pos, L.vel] = np.eye(3)
        F0[L.gyro_markov, L.gyro_markov] = -np.eye(3) / tau_markov
        if L.gnss_bias is not None:
            F0[L.gnss_bias, L.gnss_bias] = -np.eye(3) / gnss_bias_tau
        vN, vE = L.comp("vel", N), L.comp("vel", E)
        rN, rE, rD = L.comp("pos", N), L.comp("pos", E), L.comp("pos", D)
        idx = []
        idx += _pairs(L.att, L.att)                                # phi-phi
        idx += _pairs(L.att, [vN, vE, rN, rD])                     # phi-dv, phi-dr
        idx += _pairs(L.att, L.gyro_bias)                          # phi-eps_b
        idx += _pairs(L.att, L.gyro_markov)                        # phi-eps_r
        if L.gyro_scale is not None:
            idx += _pairs(L.att, L.gyro_scale)                     # phi-s_g
        if L.gyro_misalignment is not None:
            idx += _pairs(L.att, L.gyro_misalignment)              # phi-m_g
        idx += _pairs(L.vel, L.att)                                # dv-phi
        idx += _pairs(L.vel, L.vel)                                # dv-dv
        idx += _pairs(L.vel, [rN, rD])                             # dv-dr
        idx += _pairs(L.vel, L.accel_bias)                         # dv-nabla
        idx += [(rN, rN), (rN, rD), (rE, rN), (rE, rE), (rE, rD)]  # dr-dr
        rows = np.array([a for a, _ in idx])
        cols = np.array([b for _, b in idx])
        hit = _F_CACHE[key] = (F0, rows, cols)
    _F_CACHE["last"] = (L, tau_markov, gnss_bias_tau, hit)
    return hit


def error_dynamics(layout: StateLayout, c_bn: np.ndarray, f_n: np.ndarray, w_b: np.ndarray,
                   v_ned: np.ndarray, lat: float, h: float, tau_markov: float,
                   gnss_bias_tau: float = 30.0) -> np.ndarray:
    """Continuous-time F of the error state for the NED mechanisation.

    c_bn   C_b^n; f_n specific force in NED; w_b corrected w_ib^b (for the scale factor)
    v_ned  velocity; lat, h position; tau_markov, gnss_bias_tau the correlation
    times of the Gauss-Markov gyro error and of the GNSS position bias. See docs/derivations/ins-filter.md, "Dynamics":

      phi'   = -w_in x phi + dw_in(dv, dr) - C (eps_b + eps_r + diag(w) s_g + (m_x, m_y, 0) w_z)
      dv'    = f^n x phi + C nabla - (2 w_ie + w_en) x dv + v x (2 dw_ie + dw_en) + dg
      dr'    = dv + (transport terms of order v/R)
      eps_r' = -eps_r / tau;  eps_b' = nabla' = s_g' = k' = 0 (+ noise)

    Written with scalars (it runs at the covariance rate) and scattered into a
    template; tests compare it with a numerical linearisation.
    """
    F0, rows, cols = _f_template(layout, tau_markov, gnss_bias_tau)
    rm, rn = earth.radii(lat)
    rmh, rnh = rm + h, rn + h
    vn, ve, vd = float(v_ned[0]), float(v_ned[1]), float(v_ned[2])
    sl, cl = math.sin(lat), math.cos(lat)
    tl = sl / cl
    om = earth.OMEGA_IE
    iex, iez = om * cl, -om * sl                              # w_ie (y = 0)
    enx, eny, enz = ve / rnh, -vn / rmh, -ve * tl / rnh       # w_en
    wx, wy, wz = iex + enx, eny, iez + enz                    # w_in
    # partials (dL = dN / rmh, dh = -dD)
    ie_N = (-om * sl / rmh, 0.0, -om * cl / rmh)              # d w_ie / d dN
    en_vN = (0.0, -1.0 / rmh, 0.0)                            # d w_en / d dvN
    en_vE = (1.0 / rnh, 0.0, -tl / rnh)                       # d w_en / d dvE
    en_N = (0.0, 0.0, -ve / (rnh * cl * cl) / rmh)            # d w_en / d dN
    en_D = (ve / rnh**2, -vn / rmh**2, -ve * tl / rnh**2)     # d w_en / d dD
    C = np.asarray(c_bn, dtype=float)
    c = C.ravel().tolist()
    fx, fy, fz = float(f_n[0]), float(f_n[1]), float(f_n[2])
    vals = []
    # phi-phi = -[w_in x]
    vals += [0.0, wz, -wy, -wz, 0.0, wx, wy, -wx, 0.0]
    # phi-dv (vN, vE), phi-dr (dN, dD)
    for i in range(3):
        vals += [en_vN[i], en_vE[i], ie_N[i] + en_N[i], en_D[i]]
    negc = [-x for x in c]
    vals += negc                                                # phi-eps_b
    vals += negc                                                # phi-eps_r
    w0, w1, w2 = float(w_b[0]), float(w_b[1]), float(w_b[2])
    if layout.gyro_scale is not None:
        vals += [-c[0] * w0, -c[1] * w1, -c[2] * w2, -c[3] * w0, -c[4] * w1, -c[5] * w2,
                 -c[6] * w0, -c[7] * w1, -c[8] * w2]
    if layout.gyro_misalignment is not None:
        vals += [-c[0] * w2, -c[1] * w2, -c[3] * w2, -c[4] * w2, -c[6] * w2, -c[7] * w2]
    # dv-phi = [f^n x]
    vals += [0.0, -fz, fy, fz, 0.0, -fx, -fy, fx, 0.0]
    # dv-dv = -[(2 w_ie + w_en) x] + [v x] [d w_en/d dvN, d w_en/d dvE, 0]
    ox, oy, oz = 2 * iex + enx, eny, 2 * iez + enz

    def vcross(a):   # v x a
        return (ve * a[2] - vd * a[1], vd * a[0] - vn * a[2], vn * a[1] - ve * a[0])

    cn, ce = vcross(en_vN), vcross(en_vE)
    vals += [0.0 + cn[0], oz + ce[0], -oy,
             -oz + cn[1], 0.0 + ce[1], ox,
             oy + cn[2], -ox + ce[2], 0.0]
    # dv-dr: v x (2 d w_ie + d w_en) for dN, v x d w_en for dD, plus gravity
    aN = vcross((2 * ie_N[0] + en_N[0], 2 * ie_N[1] + en_N[1], 2 * ie_N[2] + en_N[2]))
    aD = vcross(en_D)
    dg_dh = 0.5 * (earth.gravity(lat, h + 1.0) - earth.gravity(lat, h - 1.0))
    dg_dL = 0.5 * (earth.gravity(lat + 1e-6, h) - earth.gravity(lat - 1e-6, h)) / 1e-6
    vals += [aN[0], aD[0], aN[1], aD[1], aN[2] + dg_dL / rmh, aD[2] - dg_dh]
    vals += c                                                   # dv-nabla
    # dr-dr transport terms
    vals += [-vd / rmh, vn / rmh, ve * tl / rmh, -vd / rnh - tl * vn / rmh, ve / rnh]
    F = F0.copy()
    F[rows, cols] = vals
    return F


def noise_density(layout: StateLayout, imu: ImuNoiseConfig, gnss_bias_std=0.0,
                  gnss_bias_tau: float = 30.0, latency_rw: float = 0.0, mount_rw: float = 0.0) -> np.ndarray:
    """Diagonal of G Q G^T (continuous). The white noises of gyro and accelerometer
    are isotropic, so C_b^n Q C_n^b = Q (docs). The latency and mount states are
    random walks (latency_rw [s/sqrt(s)], mount_rw [rad/sqrt(s)])."""
    L = layout
    q = np.zeros(L.n)
    q[L.att] = imu.gyro_noise**2
    q[L.vel] = imu.accel_noise**2
    q[L.gyro_bias] = imu.gyro_bias_rw**2
    q[L.gyro_markov] = 2.0 * imu.gyro_markov_std**2 / imu.gyro_markov_tau
    q[L.accel_bias] = imu.accel_bias_rw**2
    if L.gyro_scale is not None:
        q[L.gyro_scale] = imu.gyro_scale_rw**2
    if L.gyro_misalignment is not None:
        q[L.gyro_misalignment] = imu.gyro_scale_rw**2
    if L.gnss_bias is not None:
        q[L.gnss_bias] = 2.0 * np.asarray(gnss_bias_std, dtype=float)**2 / gnss_bias_tau
    if L.latency is not None:
        q[L.latency] = latency_rw**2
    if L.mount is not None:
        q[L.mount] = mount_rw**2
    q[L.odo_scale] = imu.odo_scale_rw**2
    return q


def discretise(layout: StateLayout, F: np.ndarray, qc_diag: np.ndarray, dt: float,
               tau_markov: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = I + A + A^2/2 + A^3/6 with A = F dt (Gauss-Markov block exact), and Q_k
    by the fifth-order expansion of the Van Loan integral (docs)."""
    n = F.shape[0]
    A = F * dt
    eye = _eye(n)
    Phi = eye + A @ (eye + 0.5 * A @ (eye + A / 3.0))
    e = math.exp(-dt / tau_markov)
    gm = layout.gyro_markov
    for i in range(gm.start, gm.stop):
        Phi[i, i] = e
    # Q_k = int_0^dt e^(F s) Qc e^(F^T s) ds = sum_m dt^(m+1)/(m+1)! M_m, to m = 4 (fifth
    # order in dt), with M_0 = Qc and M_m = F M_(m-1) + M_(m-1) F^T, the m-th derivative
    # of e^(F s) Qc e^(F^T s) at s = 0 (= sum_j C(m,j) F^j Qc F^T^(m-j)); M is symmetric,
    # so M F^T = (F M)^T and each order costs one product. The position rows are
    # reached by the attitude noise only through F^2 (phi -> dv -> dr), so their
    # g^2 N_g^2 terms are dt^4/8 (velocity-position) and dt^5/20 (position-position),
    # 0.4 % and 0.25 % of those entries at 10 Hz with a 0.015 deg/s/sqrt(Hz) gyro
    G = F * qc_diag                     # F M_0 (M_0 = diag(qc))
    M = G + G.T                         # M_1
    Qd = M * (0.5 * dt * dt)
    c = 0.5 * dt * dt
    for m in (2, 3, 4):
        G = F @ M
        M = G + G.T
        c *= dt / (m + 1)
        Qd += M * c
    Qd.flat[::n + 1] += qc_diag * dt
    return Phi, Qd


@dataclass
class UpdateResult:
    accepted: bool
    nis: float
    dof: int
    dx: np.ndarray | None = None
    innovation: np.ndarray | None = None
    s_diag: np.ndarray | None = None


class InsFilter:
    """Covariance and closed-loop update of the error state (the state itself is
    zero between updates: every estimate is fed back and reset).

    `recorder` (None by default: no cost) is told of every propagation
    (`propagated(filter, Phi, dt)`, P after it in filter.P) and every accepted
    update (`updated(filter, P_prior, dx)`, P after it in filter.P), for the
    smoother of canav.post."""

    recorder = None

    def __init__(self, layout: StateLayout, imu: ImuNoiseConfig, p0_diag: np.ndarray,
                 gnss_bias_std=0.0, gnss_bias_tau: float = 30.0, latency_rw: float = 0.0,
                 mount_rw: float = 0.0):
        self.layout = layout
        self.imu = imu
        self.n = layout.n
        self.gnss_bias_tau = gnss_bias_tau
        self.P = np.diag(np.asarray(p0_diag, dtype=float) ** 2)
        self._p0 = self.P.copy()
        self._qc = noise_density(layout, imu, gnss_bias_std, gnss_bias_tau, latency_rw, mount_rw)
        self._eye = np.eye(self.n)
        self.repairs = 0
        self._n_checks = 0
        self.extra_q = np.zeros(self.n)  # added process noise density (degraded IMU)

    def set_imu_noise(self, gyro_noise: float, accel_noise: float) -> None:
        """White-noise densities of the process noise (e.g. the ones measured at rest,
        canav.nav.measured_noise) [rad/s/sqrt(Hz), m/s^2/sqrt(Hz)]."""
        self._qc = self._qc.copy()
        self._qc[self.layout.att] = gyro_noise ** 2
        self._qc[self.layout.vel] = accel_noise ** 2

    # ---------------------------------------------------------------- predict
    def propagate(self, dt: float, c_bn, f_n, w_b, v_ned, lat, h) -> bool:
        """P <- Phi P Phi^T + Q_k over dt. Returns False if the covariance had to be repaired."""
        if dt <= 0.0:
            return True
        tau = self.imu.gyro_markov_tau
        F = error_dynamics(self.layout, c_bn, f_n, w_b, v_ned, lat, h, tau, self.gnss_bias_tau)
        qc = self._qc + self.extra_q
        Phi, Qd = discretise(self.layout, F, qc, dt, tau)
        self.P = Phi @ self.P @ Phi.T + Qd
        self._n_checks += 1
        ok = self.check(full=self._n_checks % 10 == 0)
        if self.recorder is not None:      # post-processing (canav.post.recorder)
            self.recorder.propagated(self, Phi, dt)
        return ok

    def inflate(self, sl, sigma) -> None:
        """Add sigma^2 to the diagonal of the block `sl` (e.g. after a gap)."""
        idx = range(*sl.indices(self.n)) if isinstance(sl, slice) else [sl]
        s2 = np.broadcast_to(np.asarray(sigma, dtype=float) ** 2, (len(idx),))
        for i, v in zip(idx, s2):
            self.P[i, i] += float(v)

    # ----------------------------------------------------------------- update
    def innovation_covariance(self, H: np.ndarray, R: np.ndarray) -> np.ndarray:
        """S = H P H^T + R (R a matrix or its diagonal)."""
        R = np.asarray(R, dtype=float)
        S = H @ self.P @ H.T
        if R.ndim == 1:
            S.flat[::S.shape[0] + 1] += R        # + diag(R)
        else:
            S = S + R
        return S

    def nis(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        """Normalised innovation squared z^T (H P H^T + R)^-1 z without updating."""
        S = self.innovation_covariance(H, R)
        try:
            v = float(z @ np.linalg.solve(S, np.asarray(z, dtype=float)))
        except np.linalg.LinAlgError:
            return math.inf
        return v if math.isfinite(v) else math.inf

    def update(self, z, H, R, gate: float | None = None, hold=None) -> UpdateResult:
        """Kalman update with innovation z = (computed measurement) - (measured),
        z = H x + v. Returns the error estimate dx (to be fed back) or rejects the
        measurement when its NIS exceeds `gate`.

        hold: indices of states this update does not estimate ("consider"
        states): their gain rows are zero, so their estimate stays, and the gain of
        the other states is that of the filter which knows the held states exactly
        (at their estimate): computed with the covariance conditioned on them,
        P_xx - P_xh P_hh^-1 P_hx, and the measurement without their columns
        (docs/derivations/noise-latency-mount.md, "Consider update"). Their
        uncertainty still enters every covariance: the Joseph form with the full P
        and H keeps P the exact covariance for that gain, and the NIS uses the full S."""
        z = np.asarray(z, dtype=float).reshape(-1)
        H = np.asarray(H, dtype=float).reshape(z.size, self.n)
        R = np.asarray(R, dtype=float)
        m = z.size
        diag_r = R.ndim == 1            # R given by its diagonal (the measurement models' form)
        if not math.isfinite(float(z.sum()) + float(H.sum()) + float(R.sum())):
            return UpdateResult(False, math.inf, m)
        P = self.P
        PHt = P @ H.T
        S = H @ PHt                                              # eq. 14 denominator: + R
        if diag_r:
            S.flat[::m + 1] += R        # (the zeros of a full R would add nothing off the diagonal)
        else:
            S = S + R
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return UpdateResult(False, math.inf, m)
        nis = float(z @ Sinv @ z)
        if not math.isfinite(nis) or (gate is not None and nis > gate):
            return UpdateResult(False, nis, m, innovation=z, s_diag=S.diagonal().copy())
        if hold is None:
            K = PHt @ Sinv                                       # eq. 14
        else:
            K = self._conditioned_gain(P, H, _full_r(R, m) if diag_r else R, hold)
        dx = K @ z                                               # eq. 15 (prior x = 0)
        IKH = _eye(self.n) - K @ H
        # K R for a diagonal R is K scaled by columns (the same products; the zeros add nothing)
        KR = K * R if diag_r else K @ R
        P = IKH @ P @ IKH.T + KR @ K.T                           # eq. 16, Joseph form
        P = P + P.T             # (not +=: P.T overlaps P, numpy would copy it first)
        P *= 0.5
        prior, self.P = self.P, P
        if self.recorder is not None:      # post-processing (canav.post.recorder)
            self.recorder.updated(self, prior, dx)
        return UpdateResult(True, nis, m, dx=dx, innovation=z, s_diag=S.diagonal().copy())

    @staticmethod
    def _conditioned_gain(P: np.ndarray, H: np.ndarray, R: np.ndarray, hold) -> np.ndarray:
        """Gain of the states not in `hold` for a filter that knows the held ones
        (eq. 14 with P conditioned on them and their columns of H dropped); zero rows
        for the held states."""
        n = P.shape[0]
        h = np.zeros(n, dtype=bool)
        h[np.asarray(hold, dtype=int) if not isinstance(hold, slice) else np.arange(n)[hold]] = True
        e = ~h
        Pee = P[np.ix_(e, e)]
        Peh = P[np.ix_(e, h)]
        Phh = P[np.ix_(h, h)]
        try:
            Pc = Pee - Peh @ np.linalg.solve(Phh, Peh.T)
        except np.linalg.LinAlgError:
            Pc = Pee
        He = H[:, e]
        PcHt = Pc @ He.T
        K = np.zeros((n, H.shape[0]))
        K[e, :] = PcHt @ np.linalg.inv(He @ PcHt + R)
        return K

    # ------------------------------------------------------------- integrity
    def check(self, full: bool = True) -> bool:
        """Keep P symmetric positive definite. Returns False (and repairs) if it was not.
        Without `full` only symmetry, finiteness and the diagonal are checked (the
        propagation does the Cholesky test every 10th step)."""
        P = self.P
        if not math.isfinite(float(P.sum())):
            self.P = self._p0.copy()
            self.repairs += 1
            return False
        P = 0.5 * (P + P.T)
        self.P = P
        if float(P.diagonal().min()) > 0.0 and (not full or _is_pos_def(P)):
            return True
        w, V = np.linalg.eigh(P)
        floor = 1e-12 * max(1.0, float(np.max(np.abs(w))))
        w = np.maximum(w, floor)
        self.P = (V * w) @ V.T
        self.P = 0.5 * (self.P + self.P.T)
        self.repairs += 1
        return False

    def reset_covariance(self, p0_diag: np.ndarray | None = None) -> None:
        self.P = np.diag(np.asarray(p0_diag, dtype=float) ** 2) if p0_diag is not None else self._p0.copy()


def _is_pos_def(a: np.ndarray) -> bool:
    """Whether the Cholesky factorisation of a succeeds."""
    try:
        np.linalg.cholesky(a)
        return True
    except np.linalg.LinAlgError:
        return False
