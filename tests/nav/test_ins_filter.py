"""The 18(+)-state error filter: F against a numerical linearisation of the
navigation equations, discretisation against the matrix exponential / Van
Loan, and the update (the measurement models: test_measurements.py)."""

import math

import numpy as np
import pytest
import scipy.linalg

from canav.nav import attitude, earth
from canav.nav.config import ImuNoiseConfig
from canav.nav.ins_filter import InsFilter, discretise, error_dynamics, noise_density
from canav.nav.state import E, N, Z, ins_layout, ins_layout_for

LAYOUT = ins_layout_for(gyro_scale=True, gnss_bias=True)
L = LAYOUT
TAU = 300.0
GB_TAU = 30.0
LAT, LON, H = math.radians(-33.9), math.radians(151.2), 50.0


def _vee(m):
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def _nav_derivatives(c, v, lat, h, w_b, f_b):
    """The navigation equations in NED, written independently of the filter:
    C' = C [w_ib x] - [w_in x] C, v' = C f - (2 w_ie + w_en) x v + g, L' = vN/(Rm+h),
    lambda' = vE/((Rn+h) cos L), h' = -vD."""
    rm, rn = earth.radii(lat)
    w_ie = earth.earth_rate_ned(lat)
    w_en = earth.transport_rate_ned(lat, h, v)
    c_dot = c @ attitude.skew(w_b) - attitude.skew(w_ie + w_en) @ c
    v_dot = c @ f_b - np.cross(2 * w_ie + w_en, v) + np.array([0.0, 0.0, earth.gravity(lat, h)])
    return c_dot, v_dot, np.array([v[0] / (rm + h), v[1] / ((rn + h) * math.cos(lat)), -v[2]])


def _error_derivative(x, c, v, lat, lon, h, w_b, f_b):
    """d/dt of the error state for the error x, by the definitions of the states."""
    phi, dv, dr = x[L.att], x[L.vel], x[L.pos]
    m = x[L.gyro_misalignment]
    eps = x[L.gyro_bias] + x[L.gyro_markov] + w_b * x[L.gyro_scale] + np.array([m[N], m[E], 0.0]) * w_b[Z]
    nabla = x[L.accel_bias]
    rm, rn = earth.radii(lat)
    # computed (erroneous) state and sensors
    c_hat = attitude.rotvec_to_dcm(-phi) @ c
    v_hat = v + dv
    lat_hat = lat + dr[0] / (rm + h)
    lon_hat = lon + dr[1] / ((rn + h) * math.cos(lat))
    h_hat = h - dr[2]
    cd, vd, pd = _nav_derivatives(c, v, lat, h, w_b, f_b)
    cdh, vdh, pdh = _nav_derivatives(c_hat, v_hat, lat_hat, h_hat, w_b + eps, f_b + nabla)
    # phi: C_hat C^T = I - [phi x]  =>  -[phi' x] = C_hat' C^T + C_hat C'^T
    e_dot = cdh @ c.T + c_hat @ cd.T
    phi_dot = -_vee(0.5 * (e_dot - e_dot.T))
    dv_dot = vdh - vd
    # dN = (Rm(L) + h)(L_hat - L), dE = (Rn(L) + h) cos L (lon_hat - lon), dD = -(h_hat - h)
    eps_l = 1e-7
    drm = (earth.radii(lat + eps_l)[0] - earth.radii(lat - eps_l)[0]) / (2 * eps_l)
    drn = (earth.radii(lat + eps_l)[1] - earth.radii(lat - eps_l)[1]) / (2 * eps_l)
    l_dot, lon_dot, h_dot = pd
    dn_dot = (rm + h) * (pdh[0] - pd[0]) + (drm * l_dot + h_dot) * (lat_hat - lat)
    de_dot = ((rn + h) * math.cos(lat) * (pdh[1] - pd[1])
              + ((drn * l_dot + h_dot) * math.cos(lat) - (rn + h) * math.sin(lat) * l_dot) * (lon_hat - lon))
    dd_dot = -(pdh[2] - pd[2])
    out = np.zeros(LAYOUT.n)
    out[L.att], out[L.vel], out[L.pos] = phi_dot, dv_dot, np.array([dn_dot, de_dot, dd_dot])
    out[L.gyro_markov] = -x[L.gyro_markov] / TAU
    out[L.gnss_bias] = -x[L.gnss_bias] / GB_TAU      # time-correlated GNSS error
    return out


def _steps(**by_block):
    """Finite-difference step per state, by block name."""
    out = np.zeros(L.n)
    for name, h in by_block.items():
        out[L.block(name)] = h
    assert np.all(out > 0.0), "every block needs a step"
    return out


def test_layout_blocks_in_state_order_and_optional_by_name():
    assert L.names() == ("att", "vel", "pos", "gyro_bias", "gyro_markov", "accel_bias", "gyro_scale",
                         "gyro_misalignment", "gnss_bias", "odo_scale")
    assert L.n == 27 and ins_layout_for(True).n == 24 and ins_layout_for(False).n == 19
    small = ins_layout()
    assert small.gyro_scale is None and small.gnss_bias is None and small.odo_scale == slice(18, 19)
    assert ins_layout("gnss_bias") == ins_layout_for(False, True)
    with pytest.raises(ValueError):
        ins_layout("no_such_block")
    assert L.comp("att", Z) == L.att.start + 2 and L.part("att", N, Z) == slice(L.att.start, L.att.start + 2)


def test_F_matches_numerical_linearisation():
    c = attitude.euler_to_dcm(math.radians(3), math.radians(-2), math.radians(40))
    v = np.array([2.0, 1.5, 0.1])
    w_b = np.array([0.01, -0.02, 0.3])
    f_b = np.array([0.3, -0.9, -9.7])
    F = error_dynamics(LAYOUT, c, c @ f_b, w_b, v, LAT, H, TAU, GB_TAU)
    steps = _steps(att=1e-6, vel=1e-4, pos=1.0, gyro_bias=1e-6, gyro_markov=1e-6, accel_bias=1e-4,
                   gyro_scale=1e-4, gyro_misalignment=1e-4, gnss_bias=1e-3, odo_scale=1e-4)
    F_num = np.zeros_like(F)
    for k in range(LAYOUT.n):
        x = np.zeros(LAYOUT.n)
        x[k] = steps[k]
        F_num[:, k] = (_error_derivative(x, c, v, LAT, LON, H, w_b, f_b)
                       - _error_derivative(-x, c, v, LAT, LON, H, w_b, f_b)) / (2 * steps[k])
    np.testing.assert_allclose(F, F_num, rtol=1e-5, atol=1e-9)


def test_discretisation_against_expm_and_van_loan():
    c = attitude.euler_to_dcm(0.05, -0.03, 2.0)
    F = error_dynamics(LAYOUT, c, np.array([0.5, -0.2, -9.8]), np.array([0.0, 0.0, 0.3]),
                       np.array([3.0, -1.0, 0.0]), LAT, H, TAU, GB_TAU)
    qc = noise_density(LAYOUT, ImuNoiseConfig(), 0.008, GB_TAU)
    dt = 0.1
    Phi, Qd = discretise(LAYOUT, F, qc, dt, TAU)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(F * dt), rtol=1e-4, atol=1e-7)
    # Van Loan: expm([[-F, G Q G^T], [0, F^T]] dt) -> Q_k = Phi * upper-right block
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = np.diag(qc)
    M[n:, n:] = F.T
    E = scipy.linalg.expm(M * dt)
    q_vl = E[n:, n:].T @ E[:n, n:]
    scale = np.sqrt(np.outer(np.diag(q_vl), np.diag(q_vl)))
    assert np.max(np.abs(Qd - q_vl) / np.maximum(scale, 1e-300)) < 1e-5


def test_q_recurrence_equals_the_binomial_series():
    """discretise builds M_m = F M_(m-1) + M_(m-1) F^T; the series as written in the
    derivation is sum_j C(m, j) F^j Qc F^T^(m-j): the same to round-off."""
    c = attitude.euler_to_dcm(-0.1, 0.2, 4.0)
    F = error_dynamics(LAYOUT, c, np.array([1.5, 0.7, -9.6]), np.array([0.1, -0.05, 0.4]),
                       np.array([-2.0, 4.0, 0.3]), LAT, H, TAU, GB_TAU)
    qc = noise_density(LAYOUT, ImuNoiseConfig(), 0.008, GB_TAU)
    for dt in (0.01, 0.1, 0.4):
        _, Qd = discretise(LAYOUT, F, qc, dt, TAU)
        Qc = np.diag(qc)
        Fp = [np.linalg.matrix_power(F, j) for j in range(5)]
        ref = sum(dt ** (m + 1) / math.factorial(m + 1)
                  * sum(math.comb(m, j) * Fp[j] @ Qc @ Fp[m - j].T for j in range(m + 1)) for m in range(5))
        scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
        assert np.max(np.abs(Qd - ref) / np.maximum(scale, 1e-300)) < 1e-12


def test_scalar_update_matches_hand_computed_posterior():
    lay = ins_layout_for(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 1.0))
    i = lay.comp("pos", N)
    kf.P[i, i] = 4.0
    H = np.zeros((1, lay.n))
    H[:, i] = 1.0
    res = kf.update(np.array([1.0]), H, np.array([1.0]))
    # P = 4, R = 1: K = 0.8, x = 0.8, P+ = 0.8, NIS = 1/5
    assert res.accepted
    assert res.dx[i] == pytest.approx(0.8)
    assert kf.P[i, i] == pytest.approx(0.8)
    assert res.nis == pytest.approx(0.2)
    # other states are unaffected (uncorrelated)
    assert np.allclose(np.delete(res.dx, i), 0.0)


def test_gate_rejects_and_leaves_covariance_alone():
    lay = ins_layout_for(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 0.1))
    P0 = kf.P.copy()
    H = np.zeros((3, lay.n))
    H[:, lay.pos] = np.eye(3)
    res = kf.update(np.array([1.0, 0.0, 0.0]), H, np.full(3, 0.02**2), gate=21.1)
    assert not res.accepted and res.nis > 21.1
    assert np.array_equal(kf.P, P0)
    res = kf.update(np.array([np.nan, 0.0, 0.0]), H, np.full(3, 0.02**2))
    assert not res.accepted


def test_covariance_repair():
    lay = ins_layout_for(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 0.1))
    i, j, k = lay.comp("att", N), lay.comp("att", E), lay.comp("att", Z)
    kf.P[i, j] = kf.P[j, i] = 1.0      # not positive definite
    assert kf.check() is False
    np.linalg.cholesky(kf.P)
    assert np.allclose(kf.P, kf.P.T)
    kf.P[k, k] = np.inf
    assert kf.check() is False
    assert np.all(np.isfinite(kf.P))


def test_a_new_block_anywhere_moves_no_other_entry(monkeypatch):
    """The rooms for new states: a block inserted into INS_BLOCKS (here between the
    position and the gyro bias) leaves every entry of F, Q_k and of every H of the
    existing blocks unchanged: nothing addresses the state by a number."""
    from canav.nav import measurements as M
    from canav.nav import state as S
    blocks = list(S.INS_BLOCKS)
    blocks.insert([b[0] for b in blocks].index("gyro_bias"), ("new_block", 2, False))
    monkeypatch.setattr(S, "INS_BLOCKS", tuple(blocks))
    monkeypatch.setattr(S, "INS_OPTIONAL", S.INS_OPTIONAL + ("new_block",))
    big = S.ins_layout("gyro_scale", "gyro_misalignment", "gnss_bias", "new_block")
    keep = np.array([i for i in range(big.n) if not big.new_block.start <= i < big.new_block.stop])
    assert big.n == L.n + 2 and len(keep) == L.n
    c = attitude.euler_to_dcm(0.04, -0.03, 2.5)
    args = (c, np.array([0.4, -0.3, -9.7]), np.array([0.02, -0.01, 0.3]), np.array([2.0, -1.0, 0.1]), LAT, H, TAU,
            GB_TAU)
    F, Fb = error_dynamics(L, *args), error_dynamics(big, *args)
    np.testing.assert_array_equal(Fb[np.ix_(keep, keep)], F)
    assert not Fb[big.new_block].any() and not Fb[:, big.new_block].any()
    qc, qb = noise_density(L, ImuNoiseConfig(), 0.008, GB_TAU), noise_density(big, ImuNoiseConfig(), 0.008, GB_TAU)
    np.testing.assert_array_equal(qb[keep], qc)
    Phi, Qd = discretise(L, F, qc, 0.1, TAU)
    Phib, Qdb = discretise(big, Fb, qb, 0.1, TAU)
    np.testing.assert_allclose(Phib[np.ix_(keep, keep)], Phi, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(Qdb[np.ix_(keep, keep)], Qd, rtol=1e-12, atol=1e-24)
    w_ie = earth.earth_rate_ned(LAT)
    v, w, lev = np.array([2.0, 0.3, 0.0]), np.array([0.01, 0.0, 0.2]), np.array([-0.5, 0.0, 1.0])
    for model in (lambda lay: M.nonholonomic(lay, c, v, w, w_ie, lev, 0.1, 0.1)[1],
                  lambda lay: M.wheel_speed(lay, c, v, w, w_ie, lev, 2.0, 1, 0.01, 0.05, 0.01)[1],
                  lambda lay: M.zero_velocity_rate(lay, c, v, w, w_ie, 1.0, 1.0)[1],
                  lambda lay: M.gnss_position(lay, LAT, LON, H, c, lev, LAT, LON, H, 0.01, 0.02, [0.0] * 3)[1],
                  lambda lay: M.pitch_heading(lay, -0.03, 2.5, 2.5, 0.01, -0.03, 0.01)[1]):
        np.testing.assert_array_equal(model(big)[:, keep], model(L))
        assert not model(big)[:, big.new_block].any()


def test_consider_update_gain_is_that_of_a_filter_knowing_the_held_state():
    """Hand-computed scalar case (docs/derivations/noise-latency-mount.md, "Consider
    update"): position p (var 4) and latency tau (var 0.01 s^2, correlated with p),
    one fix z = p - v dtau + w with v = 3 m/s, R = 1. The gain of p is that of the
    filter which knows tau: with p conditioned on tau, P_p|tau = 4 - c^2 / 0.01,
    K_p = P_p|tau / (P_p|tau + R); tau's gain is 0; P+ is the Joseph form with the
    full P and H (the exact covariance for that gain) and the NIS uses the full S."""
    lay = ins_layout_for(gyro_scale=False, latency=True)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 1.0))
    kf.P[:] = 0.0
    np.fill_diagonal(kf.P, 1.0)
    i, j = lay.comp("pos", N), lay.comp("latency", 0)
    v, c = 3.0, -0.1
    kf.P[i, i], kf.P[j, j], kf.P[i, j], kf.P[j, i] = 4.0, 0.01, c, c
    H = np.zeros((1, lay.n))
    H[0, i], H[0, j] = 1.0, -v
    P = kf.P[np.ix_([i, j], [i, j])].copy()
    h = np.array([1.0, -v])
    res = kf.update(np.array([2.0]), H, np.array([1.0]), hold=[j])
    p_cond = 4.0 - c * c / 0.01                      # 3.0
    k = p_cond / (p_cond + 1.0)                      # 0.75
    assert res.dx[i] == pytest.approx(2.0 * k)
    assert res.dx[j] == 0.0
    S = h @ P @ h + 1.0
    assert res.nis == pytest.approx(4.0 / S)
    IKH = np.eye(2) - np.outer([k, 0.0], h)
    P_post = IKH @ P @ IKH.T + np.outer([k, 0.0], [k, 0.0]) * 1.0
    assert kf.P[np.ix_([i, j], [i, j])] == pytest.approx(P_post)
    # Monte Carlo: P+ is the covariance of the error left by that gain
    rng = np.random.default_rng(5)
    x = rng.multivariate_normal([0.0, 0.0], P, 200000)
    w = rng.normal(0.0, 1.0, len(x))
    e = x - np.outer(k * (x @ h + w), [1.0, 0.0])
    assert np.cov(e.T) == pytest.approx(P_post, rel=0.02, abs=1e-4)
