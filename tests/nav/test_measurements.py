"""Every measurement model of canav.nav.measurements against a numerical
Jacobian: the true state is perturbed by an error state x (computed minus true;
the sensor states are the errors of the corrected sensor outputs), the model
recomputes z from the perturbed state, and dz/dx by central differences must
equal the model's H. The measured values come from the true state alone."""

import math

import numpy as np
import pytest

from canav.nav import attitude, earth
from canav.nav import measurements as M
from canav.nav.state import E, N, X, Y, Z, ins_layout_for

L = ins_layout_for(gyro_scale=True, gnss_bias=True)
LAT, LON, HGT = math.radians(52.1), math.radians(10.3), 80.0
IMU_TO_ANTENNA = np.array([1.0, 0.2, -2.0])
IMU_TO_CONTROL = np.array([-0.5, 0.0, 1.0])
STEPS = dict(att=1e-6, vel=1e-5, pos=1e-2, gyro_bias=1e-6, gyro_markov=1e-6, accel_bias=1e-4,
             gyro_scale=1e-4, gyro_misalignment=1e-4, gnss_bias=1e-3, odo_scale=1e-4)
ATTITUDES = [(0.03, -0.05, 2.2), (-0.1, 0.15, 5.9), (0.0, 0.0, 0.3)]


def _steps(**override):
    h = np.zeros(L.n)
    for name, v in {**STEPS, **override}.items():
        h[L.block(name)] = v
    assert np.all(h > 0.0)
    return h


class Truth:
    """A true state and the computed state for an error x."""

    def __init__(self, euler, v=(2.0, -1.5, 0.1), w=(0.02, -0.01, 0.25)):
        self.c = attitude.euler_to_dcm(*euler)
        self.v = np.array(v, dtype=float)
        self.w = np.array(w, dtype=float)        # true w_ib^b

    def computed(self, x):
        rm, rn = earth.radii(LAT)
        c_hat = attitude.rotvec_to_dcm(-x[L.att]) @ self.c        # C_hat = (I - [phi x]) C
        v_hat = self.v + x[L.vel]
        dr = x[L.pos]
        lat = LAT + dr[N] / (rm + HGT)
        lon = LON + dr[E] / ((rn + HGT) * math.cos(LAT))
        h = HGT - dr[Z]
        m = x[L.gyro_misalignment]
        w_hat = (self.w + x[L.gyro_bias] + x[L.gyro_markov] + self.w * x[L.gyro_scale]
                 + np.array([m[X], m[Y], 0.0]) * self.w[Z])
        return c_hat, v_hat, (lat, lon, h), w_hat


def _jacobian(z_of, **steps):
    h = _steps(**steps)
    cols = []
    for k in range(L.n):
        x = np.zeros(L.n)
        x[k] = h[k]
        cols.append((np.asarray(z_of(x)) - np.asarray(z_of(-x))) / (2 * h[k]))
    return np.array(cols).T


@pytest.mark.parametrize("euler", ATTITUDES)
@pytest.mark.parametrize("with_height", [True, False])
def test_gnss_position_rows(euler, with_height):
    tr = Truth(euler)
    b_true = np.array([0.01, -0.02, 0.03])            # GNSS = true antenna + b_true
    ant = earth.offset_geodetic(LAT, LON, HGT, tr.c @ IMU_TO_ANTENNA)
    fix = earth.offset_geodetic(*ant, b_true)

    def z_of(x):
        c_hat, _, (lat, lon, h), _ = tr.computed(x)
        b_hat = b_true - x[L.gnss_bias]               # the state: b_true - b_hat
        return M.gnss_position(L, lat, lon, h, c_hat, IMU_TO_ANTENNA, fix[0], fix[1],
                               fix[2] if with_height else None, 0.02, 0.04, b_hat)[0]

    z, H, R = M.gnss_position(L, LAT, LON, HGT, tr.c, IMU_TO_ANTENNA, fix[0], fix[1],
                              fix[2] if with_height else None, 0.02, 0.04, b_true)
    m = 3 if with_height else 2
    assert z.shape == (m,) and H.shape == (m, L.n) and R.shape == (m,)
    np.testing.assert_allclose(z, 0.0, atol=1e-6)     # noise-free fix at the truth
    # steps large enough for the geodetic coordinates' resolution (~1e-9 m)
    np.testing.assert_allclose(_jacobian(z_of, att=1e-4, pos=1.0, gnss_bias=0.1), H, atol=1e-6, rtol=1e-5)
    np.testing.assert_array_equal(R, [0.02 ** 2, 0.02 ** 2, 0.04 ** 2][:m])


@pytest.mark.parametrize("age", [0.0, 0.12, 0.4])
def test_gnss_position_rows_of_a_past_fix(age):
    """The error state is the filter's at t; the fix is of t - age, where the INS
    was at its state now moved back by its own (erroneous) velocity: a constant
    velocity error dv over the age leaves dr - dv age at the fix."""
    tr = Truth(ATTITUDES[1])
    b_true = np.array([0.01, -0.02, 0.03])
    back = -tr.v * age                                # the IMU at t - age, NED offset from now
    ant = earth.offset_geodetic(*earth.offset_geodetic(LAT, LON, HGT, back), tr.c @ IMU_TO_ANTENNA)
    fix = earth.offset_geodetic(*ant, b_true)

    def z_of(x):
        c_hat, v_hat, (lat, lon, h), _ = tr.computed(x)
        past = earth.offset_geodetic(lat, lon, h, -v_hat * age)
        return M.gnss_position(L, *past, c_hat, IMU_TO_ANTENNA, *fix, 0.02, 0.04, b_true - x[L.gnss_bias],
                               None, age)[0]

    z, H, _ = M.gnss_position(L, *earth.offset_geodetic(LAT, LON, HGT, back), tr.c, IMU_TO_ANTENNA, *fix,
                              0.02, 0.04, b_true, None, age)
    np.testing.assert_allclose(z, 0.0, atol=1e-6)
    np.testing.assert_allclose(_jacobian(z_of, att=1e-4, pos=1.0, gnss_bias=0.1, vel=1e-2), H, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(H[:, L.vel], -age * np.eye(3), atol=1e-12)


@pytest.mark.parametrize("euler", ATTITUDES)
def test_pitch_heading_rows(euler):
    tr = Truth(euler)
    _, pitch, yaw = euler
    psi_ref, theta_ref = yaw + 0.01, pitch - 0.02

    def z_of(x):
        c_hat = tr.computed(x)[0]
        _, p, y = attitude.dcm_to_euler(c_hat)
        return M.pitch_heading(L, p, y, psi_ref, 0.01, theta_ref, 0.02)[0]

    z, H, R = M.pitch_heading(L, pitch, yaw, psi_ref, 0.01, theta_ref, 0.02)
    np.testing.assert_allclose(z, [-0.01, 0.02], atol=1e-12)
    np.testing.assert_allclose(_jacobian(z_of), H, atol=1e-6, rtol=1e-5)
    np.testing.assert_array_equal(R, [0.01 ** 2, 0.02 ** 2])
    # a row without a sigma is left out; none at all: no measurement
    z1, H1, _ = M.pitch_heading(L, pitch, yaw, psi_ref, None, theta_ref, 0.02)
    np.testing.assert_array_equal(H1, H[1:])
    assert M.pitch_heading(L, pitch, yaw, psi_ref, None, theta_ref, None) is None


def test_euler_jacobian_roll_row():
    for roll, pitch, yaw in ATTITUDES:
        c = attitude.euler_to_dcm(roll, pitch, yaw)
        J = M.euler_jacobian(pitch, yaw)
        h = 1e-6
        for k in range(3):
            phi = np.zeros(3)
            phi[k] = h
            e_p = np.array(attitude.dcm_to_euler(attitude.rotvec_to_dcm(-phi) @ c))
            e_m = np.array(attitude.dcm_to_euler(attitude.rotvec_to_dcm(phi) @ c))
            d = e_p - e_m
            d[Z] = attitude.wrap_pi(d[Z])
            np.testing.assert_allclose(d / (2 * h), J[:, k], atol=2e-6)


def _earth_rate_term(c, lever):
    """d/dphi of the body-point velocity through w_eb = w - C^T w_ie, which the
    body-velocity rows neglect (|w_ie| |l| ~ 1e-4 m/s per rad): -[l x] C^T [w_ie x]."""
    return -attitude.skew(lever) @ c.T @ attitude.skew(earth.earth_rate_ned(LAT))


@pytest.mark.parametrize("euler", ATTITUDES)
def test_nonholonomic_rows(euler):
    tr = Truth(euler)

    def z_of(x):
        c_hat, v_hat, (lat, _, _), w_hat = tr.computed(x)
        return M.nonholonomic(L, c_hat, v_hat, w_hat, earth.earth_rate_ned(lat), IMU_TO_CONTROL, 0.1, 0.05)[0]

    z, H, R = M.nonholonomic(L, tr.c, tr.v, tr.w, earth.earth_rate_ned(LAT), IMU_TO_CONTROL, 0.1, 0.05)
    w_eb = tr.w - tr.c.T @ earth.earth_rate_ned(LAT)
    np.testing.assert_allclose(z, (tr.c.T @ tr.v + np.cross(w_eb, IMU_TO_CONTROL))[Y:], rtol=1e-12)
    ref = H.copy()
    ref[:, L.att] += _earth_rate_term(tr.c, IMU_TO_CONTROL)[Y:]
    np.testing.assert_allclose(_jacobian(z_of), ref, atol=2e-7, rtol=1e-5)
    np.testing.assert_array_equal(R, [0.1 ** 2, 0.05 ** 2])


@pytest.mark.parametrize("euler", ATTITUDES)
def test_nonholonomic_lateral_variance_grows_with_the_lateral_acceleration(euler):
    """Slip angle beta = k a_lat, a_lat = w_z v_x: the lateral variance is
    sigma^2 + (v_x k a_lat)^2 (the axle's lateral velocity v_x beta), the
    vertical one and z, H are those without slip."""
    tr = Truth(euler)
    w_ie = earth.earth_rate_ned(LAT)
    k = math.radians(0.5)
    z0, H0, R0 = M.nonholonomic(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05)
    z, H, R = M.nonholonomic(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05, k)
    np.testing.assert_array_equal(z, z0)
    np.testing.assert_array_equal(H, H0)
    w_eb = tr.w - tr.c.T @ w_ie
    v_x = float((tr.c.T @ tr.v + np.cross(w_eb, IMU_TO_CONTROL))[X])
    a_lat = w_eb[Z] * v_x
    np.testing.assert_allclose(R, [0.1 ** 2 + (v_x * k * a_lat) ** 2, 0.05 ** 2], rtol=1e-12)
    assert R[0] > R0[0] + 1e-6
    # no turn, no slip: the straight-line sigma
    tr.w = np.array([0.02, -0.01, 0.0]) + tr.c.T @ w_ie
    np.testing.assert_allclose(M.nonholonomic(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05, k)[2],
                               [0.1 ** 2, 0.05 ** 2], rtol=1e-12)


def test_correlated_error_applied_as_white_keeps_the_variance_honest():
    """A constant error (sigma s, lasting tau) entering n = tau/dt scalar
    updates of one state: with R = (s f)^2 the filter's variance after them is
    s^2, the true error variance of their mean (analytic case)."""
    s, tau, dt = 0.2, 3.0, 0.2
    f = M.correlated_as_white(tau, dt)
    assert f == pytest.approx(math.sqrt(15.0))
    p = 1e6
    for _ in range(round(tau / dt)):
        p = p * (s * f) ** 2 / (p + (s * f) ** 2)
    assert p == pytest.approx(s * s, rel=1e-4)
    assert M.correlated_as_white(0.1, 0.2) == 1.0      # shorter than the interval: white
    assert M.correlated_as_white(3.0, 0.0) == 1.0


@pytest.mark.parametrize("euler", ATTITUDES)
@pytest.mark.parametrize("direction", [1, -1])
def test_wheel_speed_rows(euler, direction):
    tr = Truth(euler)
    tr.v = tr.c @ np.array([direction * 2.0, 0.05, 0.02])   # along +-body x (with a little slip)
    k_true = 0.03
    w_eb = tr.w - tr.c.T @ earth.earth_rate_ned(LAT)
    v_fwd = float((tr.c.T @ tr.v + np.cross(w_eb, IMU_TO_CONTROL))[X])
    speed = (1.0 + k_true) * abs(v_fwd)                 # the raw wheel speed

    def z_of(x):
        c_hat, v_hat, (lat, _, _), w_hat = tr.computed(x)
        # the state is the relative error of the corrected speed: v_c = v (1 + x_k)
        k_hat = (1.0 + k_true) / (1.0 + x[L.odo_scale][0]) - 1.0
        return M.wheel_speed(L, c_hat, v_hat, w_hat, earth.earth_rate_ned(lat), IMU_TO_CONTROL, speed,
                             direction, k_hat, 0.05, 0.01)[0]

    z, H, R = M.wheel_speed(L, tr.c, tr.v, tr.w, earth.earth_rate_ned(LAT), IMU_TO_CONTROL, speed,
                            direction, k_true, 0.05, 0.01)
    np.testing.assert_allclose(z, 0.0, atol=1e-12)
    ref = H.copy()
    ref[:, L.att] += _earth_rate_term(tr.c, IMU_TO_CONTROL)[X:Y]
    np.testing.assert_allclose(_jacobian(z_of), ref, atol=2e-7, rtol=1e-5)
    assert R[0] == pytest.approx((0.05 + 0.01 * abs(v_fwd)) ** 2)
    # direction unknown (0): the sign of the INS's own forward velocity
    z0 = M.wheel_speed(L, tr.c, tr.v, tr.w, earth.earth_rate_ned(LAT), IMU_TO_CONTROL, speed, 0, k_true,
                       0.05, 0.01)[0]
    np.testing.assert_allclose(z0, z, atol=1e-12)


@pytest.mark.parametrize("euler", ATTITUDES)
def test_zero_velocity_rate_rows(euler):
    w_ie = earth.earth_rate_ned(LAT)
    tr = Truth(euler, v=(0.0, 0.0, 0.0))
    tr.w = tr.c.T @ w_ie                                # at rest: the gyro sees the Earth rate

    def z_of(x):
        c_hat, v_hat, _, w_hat = tr.computed(x)
        return M.zero_velocity_rate(L, c_hat, v_hat, w_hat, w_ie, 1e-4, 1e-6)[0]

    z, H, R = M.zero_velocity_rate(L, tr.c, tr.v, tr.w, w_ie, 1e-4, 1e-6)
    np.testing.assert_allclose(z, 0.0, atol=1e-18)
    # the rate rows neglect the Earth-rate term of C_hat^T w_ie in phi: C^T [w_ie x]
    ref = H.copy()
    ref[3:6, L.att] += tr.c.T @ attitude.skew(w_ie)
    np.testing.assert_allclose(_jacobian(z_of), ref, atol=1e-9, rtol=1e-5)
    np.testing.assert_array_equal(R, [1e-4] * 3 + [1e-6] * 3)


def test_rows_of_a_layout_without_optional_blocks():
    """The same models on the smallest layout: no columns for absent blocks."""
    small = ins_layout_for(gyro_scale=False)
    tr = Truth(ATTITUDES[0])
    w_ie = earth.earth_rate_ned(LAT)
    full = M.nonholonomic(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05)[1]
    part = M.nonholonomic(small, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05)[1]
    for name in small.names():
        np.testing.assert_array_equal(part[:, small.block(name)], full[:, L.block(name)])
    assert M.zero_velocity_rate(small, tr.c, tr.v, tr.w, w_ie, 1.0, 1.0)[1].shape == (6, small.n)


def test_latency_and_mount_blocks_add_columns_only():
    """With the latency and mount blocks (tests/nav/test_latency_mount_rows.py checks
    their columns against numerical Jacobians) every other column is the one of the
    layout without them, checked against its numerical Jacobian above."""
    big = ins_layout_for(gyro_scale=True, gnss_bias=True, latency=True, mount=True)
    tr = Truth(ATTITUDES[1])
    w_ie = earth.earth_rate_ned(LAT)
    ant = earth.offset_geodetic(LAT, LON, HGT, tr.c @ IMU_TO_ANTENNA)
    v_ant = np.array([2.0, -1.0, 0.1])
    pairs = [
        (M.gnss_position(L, LAT, LON, HGT, tr.c, IMU_TO_ANTENNA, *ant, 0.02, 0.04, np.zeros(3))[1],
         M.gnss_position(big, LAT, LON, HGT, tr.c, IMU_TO_ANTENNA, *ant, 0.02, 0.04, np.zeros(3), v_ant)[1]),
        (M.pitch_heading(L, 0.15, 5.9, 5.9, 0.01, 0.15, 0.02)[1],
         M.pitch_heading(big, 0.15, 5.9, 5.9, 0.01, 0.15, 0.02, (0.01, 0.2), tr.c)[1]),
        (M.nonholonomic(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05)[1],
         M.nonholonomic(big, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 0.1, 0.05)[1]),
        (M.wheel_speed(L, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 2.0, 1, 0.01, 0.05, 0.01)[1],
         M.wheel_speed(big, tr.c, tr.v, tr.w, w_ie, IMU_TO_CONTROL, 2.0, 1, 0.01, 0.05, 0.01)[1]),
    ]
    for h_small, h_big in pairs:
        for name in L.names():
            np.testing.assert_array_equal(h_big[:, big.block(name)], h_small[:, L.block(name)])
        assert np.any(h_big[:, big.mount] != 0.0)
    # the latency column: -v_antenna in the position rows, -rate in the Euler rows (heading first)
    np.testing.assert_array_equal(pairs[0][1][:, big.latency].ravel(), -v_ant)
    np.testing.assert_array_equal(pairs[1][1][:, big.latency].ravel(), [-0.2, -0.01])
