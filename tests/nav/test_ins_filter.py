"""The 18(+)-state error filter: F against a numerical linearisation of the
navigation equations, every H against finite differences of perturbed states,
discretisation against the matrix exponential / Van Loan, and the update."""

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from canav.nav import attitude, earth
from canav.nav.config import ImuNoiseConfig
from canav.nav.ins_filter import (InsFilter, StateLayout, discretise, error_dynamics, h_body_velocity,
                                  h_euler, h_position, h_roll, h_zero_rate, noise_density)

LAYOUT = StateLayout(gyro_scale=True, gnss_bias=True, gnss_bias_tau=30.0)
TAU = 300.0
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
    phi, dv, dr = x[0:3], x[3:6], x[6:9]
    eps = x[9:12] + x[12:15] + w_b * x[18:21] + np.array([x[21], x[22], 0.0]) * w_b[2]
    nabla = x[15:18]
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
    out[0:3], out[3:6], out[6:9] = phi_dot, dv_dot, np.array([dn_dot, de_dot, dd_dot])
    out[12:15] = -x[12:15] / TAU
    out[23:26] = -x[23:26] / 30.0      # time-correlated GNSS error
    return out


def test_F_matches_numerical_linearisation():
    c = attitude.euler_to_dcm(math.radians(3), math.radians(-2), math.radians(40))
    v = np.array([2.0, 1.5, 0.1])
    w_b = np.array([0.01, -0.02, 0.3])
    f_b = np.array([0.3, -0.9, -9.7])
    F = error_dynamics(LAYOUT, c, c @ f_b, w_b, v, LAT, H, TAU)
    steps = [1e-6] * 3 + [1e-4] * 3 + [1.0] * 3 + [1e-6] * 6 + [1e-4] * 3 + [1e-4] * 5 + [1e-3] * 3 + [1e-4]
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
                       np.array([3.0, -1.0, 0.0]), LAT, H, TAU)
    qc = noise_density(LAYOUT, ImuNoiseConfig())
    dt = 0.1
    Phi, Qd = discretise(F, qc, dt, TAU)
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
                       np.array([-2.0, 4.0, 0.3]), LAT, H, TAU)
    qc = noise_density(LAYOUT, ImuNoiseConfig())
    for dt in (0.01, 0.1, 0.4):
        _, Qd = discretise(F, qc, dt, TAU)
        Qc = np.diag(qc)
        Fp = [np.linalg.matrix_power(F, j) for j in range(5)]
        ref = sum(dt ** (m + 1) / math.factorial(m + 1)
                  * sum(math.comb(m, j) * Fp[j] @ Qc @ Fp[m - j].T for j in range(m + 1)) for m in range(5))
        scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
        assert np.max(np.abs(Qd - ref) / np.maximum(scale, 1e-300)) < 1e-12


@settings(max_examples=40, deadline=None)
@given(roll=st.floats(-0.5, 0.5), pitch=st.floats(-1.2, 1.2), yaw=st.floats(0, 2 * math.pi))
def test_euler_rows_against_perturbed_dcms(roll, pitch, yaw):
    c = attitude.euler_to_dcm(roll, pitch, yaw)
    H = np.vstack([h_roll(LAYOUT, pitch, yaw), h_euler(LAYOUT, pitch, yaw)])   # roll, pitch, yaw
    h = 1e-6
    for k in range(3):
        phi = np.zeros(3)
        phi[k] = h
        e_p = np.array(attitude.dcm_to_euler(attitude.rotvec_to_dcm(-phi) @ c))
        e_m = np.array(attitude.dcm_to_euler(attitude.rotvec_to_dcm(phi) @ c))
        d = (e_p - e_m)
        d[2] = attitude.wrap_pi(d[2])
        np.testing.assert_allclose(d / (2 * h), H[:, k], atol=2e-5, rtol=1e-4)


def test_position_rows_with_lever_arm():
    c = attitude.euler_to_dcm(0.04, -0.02, 0.7)
    lever = np.array([1.0, 0.0, -2.0])
    H = h_position(LAYOUT, c, lever)
    x = np.zeros(LAYOUT.n)
    x[0:3] = [1e-3, -2e-3, 5e-3]
    x[6:9] = [0.1, -0.2, 0.05]
    x[23:26] = [0.01, -0.02, 0.03]   # GNSS correlated error b_r: GNSS = true + b_r
    # r_ant(computed) - r_GNSS = dr + C_hat l - C l - b_r
    d = x[6:9] + (attitude.rotvec_to_dcm(-x[0:3]) @ c - c) @ lever - x[23:26]
    np.testing.assert_allclose(H @ x, d, atol=2e-5)


def test_body_velocity_rows_nhc_and_wheel():
    c = attitude.euler_to_dcm(0.03, -0.05, 2.2)
    v = np.array([-2.0, 2.5, 0.2])
    w = np.array([0.02, -0.01, 0.25])
    lever = np.array([-0.5, 0.0, 1.0])   # IMU -> rear axle

    def vp(x):
        c_hat = attitude.rotvec_to_dcm(-x[0:3]) @ c
        w_hat = w + x[9:12] + x[12:15] + w * x[18:21] + np.array([x[21], x[22], 0.0]) * w[2]
        return c_hat.T @ (v + x[3:6]) + np.cross(w_hat, lever)

    H = h_body_velocity(LAYOUT, c, v, w, lever)
    steps = [1e-6] * 3 + [1e-5] * 3 + [1.0] * 3 + [1e-6] * 6 + [1e-4] * 3 + [1e-5] * 5 + [1e-3] * 3 + [1e-4]
    for k in range(LAYOUT.n):
        x = np.zeros(LAYOUT.n)
        x[k] = steps[k]
        np.testing.assert_allclose((vp(x) - vp(-x)) / (2 * steps[k]), H[:, k], atol=1e-7, rtol=1e-5)


def test_zero_rate_rows():
    w = np.array([0.001, 0.002, -0.003])
    H = h_zero_rate(LAYOUT, w)
    x = np.zeros(LAYOUT.n)
    x[9:12] = [1e-3, 2e-3, 3e-3]
    x[12:15] = [-1e-4, 0.0, 1e-4]
    x[18:21] = [0.01, 0.02, 0.03]
    x[21:23] = [0.002, -0.001]
    np.testing.assert_allclose(H @ x, x[9:12] + x[12:15] + w * x[18:21] + np.array([x[21], x[22], 0.0]) * w[2])


def test_scalar_update_matches_hand_computed_posterior():
    lay = StateLayout(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 1.0))
    kf.P[6, 6] = 4.0
    H = np.zeros((1, lay.n))
    H[0, 6] = 1.0
    res = kf.update(np.array([1.0]), H, np.array([1.0]))
    # P = 4, R = 1: K = 0.8, x = 0.8, P+ = 0.8, NIS = 1/5
    assert res.accepted
    assert res.dx[6] == pytest.approx(0.8)
    assert kf.P[6, 6] == pytest.approx(0.8)
    assert res.nis == pytest.approx(0.2)
    # other states are unaffected (uncorrelated)
    assert np.allclose(np.delete(res.dx, 6), 0.0)


def test_gate_rejects_and_leaves_covariance_alone():
    lay = StateLayout(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 0.1))
    P0 = kf.P.copy()
    H = np.zeros((3, lay.n))
    H[:, 6:9] = np.eye(3)
    res = kf.update(np.array([1.0, 0.0, 0.0]), H, np.full(3, 0.02**2), gate=21.1)
    assert not res.accepted and res.nis > 21.1
    assert np.array_equal(kf.P, P0)
    res = kf.update(np.array([np.nan, 0.0, 0.0]), H, np.full(3, 0.02**2))
    assert not res.accepted


def test_covariance_repair():
    lay = StateLayout(gyro_scale=False)
    kf = InsFilter(lay, ImuNoiseConfig(), np.full(lay.n, 0.1))
    kf.P[0, 1] = kf.P[1, 0] = 1.0      # not positive definite
    assert kf.check() is False
    np.linalg.cholesky(kf.P)
    assert np.allclose(kf.P, kf.P.T)
    kf.P[2, 2] = np.inf
    assert kf.check() is False
    assert np.all(np.isfinite(kf.P))
