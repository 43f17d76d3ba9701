"""The latency and mount-residual columns of H (canav.nav.measurements) against
numerical Jacobians of the measurement models written from their definitions
(docs/derivations/noise-latency-mount.md)."""

import math

import numpy as np
import pytest

from canav.nav import attitude, earth
from canav.nav import measurements as M
from canav.nav.lever_arm import antenna_velocity_in_turn
from canav.nav.measurements import mount_velocity_columns
from canav.nav.state import ins_layout_for

LAY = ins_layout_for(gyro_scale=True, gnss_bias=True, latency=True, mount=True)
LAT0 = LAY.comp("latency", 0)
PITCH_MU, YAW_MU = LAY.comp("mount", 0), LAY.comp("mount", 1)


def test_layout_blocks_are_distinct_and_odo_last():
    idx = []
    for name in LAY.names():
        idx += list(range(*LAY.block(name).indices(LAY.n)))
    assert sorted(idx) == list(range(LAY.n)) and LAY.n == 30 and LAY.odo_scale.start == LAY.n - 1
    lay = ins_layout_for(gyro_scale=False, latency=True)
    assert lay.size("latency") == 1 and lay.mount is None and lay.n == 20


def h_position(lay, c, lever, v_ant=None):
    """H of the GNSS position rows at the truth (the fix where the INS puts the antenna)."""
    lat, lon, h = math.radians(50.0), math.radians(8.0), 100.0
    ant = earth.offset_geodetic(lat, lon, h, c @ lever)
    return M.gnss_position(lay, lat, lon, h, c, lever, ant[0], ant[1], ant[2], 0.02, 0.04,
                           np.zeros(3), v_ant)[1]


def h_euler(lay, pitch, yaw, rates=None, c_bn=None):
    """H of the (pitch, yaw) rows, in that order (pitch_heading puts heading first)."""
    H = M.pitch_heading(lay, pitch, yaw, yaw, 0.01, pitch, 0.01, rates, c_bn)[1]
    return H[[1, 0]]


def _trajectory(t):
    """A turning, accelerating vehicle: IMU position (NED, m), C_b^n."""
    yaw = 0.3 + 0.25 * t + 0.02 * t * t
    pitch = 0.02 * math.sin(0.7 * t)
    roll = 0.03 * math.cos(0.5 * t)
    r = np.array([3.0 * t + 0.4 * t * t, 1.5 * math.sin(0.8 * t) * 4.0, -0.1 * t])
    return r, attitude.euler_to_dcm(roll, pitch, yaw)


def test_latency_column_is_minus_the_antenna_velocity():
    lever = np.array([1.5, 0.3, -3.0])
    t_rx, tau = 7.0, 0.06

    def ant(t):
        r, c = _trajectory(t)
        return r + c @ lever

    def z(dtau):
        # INS looked up at t_rx - tau_hat, tau_hat = tau + dtau; the fix: the antenna at t_rx - tau
        return ant(t_rx - (tau + dtau)) - ant(t_rx - tau)

    h = 1e-5
    num = (z(h) - z(-h)) / (2 * h)
    # the antenna's velocity by its own finite difference (not the filter's formula)
    v_ant = (ant(t_rx - tau + 1e-6) - ant(t_rx - tau - 1e-6)) / 2e-6
    _, c = _trajectory(t_rx - tau)
    H = h_position(LAY, c, lever, v_ant)
    np.testing.assert_allclose(H[:, LAT0], num, rtol=1e-6, atol=1e-9)


def _level_turn(t):
    """A level vehicle turning at a varying rate: IMU position (NED, m), C_b^n, body rate."""
    yaw = 0.3 + 0.25 * t + 0.02 * t * t
    r = np.array([3.0 * t + 0.4 * t * t, 6.0 * math.sin(0.8 * t), 0.0])
    return r, attitude.euler_to_dcm(0.0, 0.0, yaw), np.array([0.0, 0.0, 0.25 + 0.04 * t])


def test_latency_column_velocity_of_a_level_turn_is_the_antennas():
    lever = np.array([1.5, 0.3, -3.0])
    t, h = 4.0, 1e-6

    def ant(t):
        r, c, _ = _level_turn(t)
        return r + c @ lever

    r, c, w = _level_turn(t)
    v_imu = (_level_turn(t + h)[0] - _level_turn(t - h)[0]) / (2 * h)
    v_ant = (ant(t + h) - ant(t - h)) / (2 * h)       # by its own finite difference
    np.testing.assert_allclose(antenna_velocity_in_turn(v_imu, c, w, lever), v_ant, atol=1e-6)


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.7), (0.1, -0.08, 2.1)])
def test_latency_column_velocity_leaves_the_roll_and_pitch_rates_out(rpy):
    """The vibration on the roll and pitch gyros times the tall lever arm is noise
    correlated with the attitude error: only the turn about the vertical enters."""
    lever = np.array([1.5, 0.3, -3.0])
    c = attitude.euler_to_dcm(*rpy)
    v = np.array([2.0, -0.5, 0.1])
    w_turn = c.T @ np.array([0.0, 0.0, 0.3])          # a turn about the local vertical
    base = antenna_velocity_in_turn(v, c, w_turn, lever)
    np.testing.assert_allclose(base, v + c @ np.cross(w_turn, lever), atol=1e-12)
    for k in range(2):                                # body rates about the horizontal axes
        e = np.zeros(3)
        e[k] = 0.05
        w = w_turn + c.T @ e
        np.testing.assert_allclose(antenna_velocity_in_turn(v, c, w, lever), base, atol=1e-12)
        assert np.linalg.norm(v + c @ np.cross(w, lever) - base) > 0.1   # 3 m x 0.05 rad/s


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.05, -0.08, 2.1), (-0.2, 0.15, -1.0)])
def test_position_mount_columns(rpy):
    c = attitude.euler_to_dcm(*rpy)           # C_b^n of the INS body
    lever = np.array([1.5, 0.3, -3.0])        # IMU -> antenna in vehicle axes

    def z(mu):
        # the body is rotated by mu from the vehicle: C_v^b = R(mu)^T, true point r + C_b^n C_v^b l
        c_vb = attitude.rotvec_to_dcm(np.array([0.0, mu[0], mu[1]])).T
        return c @ lever - c @ c_vb @ lever

    H = h_position(LAY, c, lever)
    for k in range(2):
        e = np.zeros(2)
        e[k] = 1e-6
        np.testing.assert_allclose(H[:, PITCH_MU + k], (z(e) - z(-e)) / 2e-6, atol=1e-8)


def test_velocity_mount_columns():
    v_v = np.array([3.2, 0.0, 0.0])    # the vehicle's velocity in its own axes (NHC: y = z = 0)

    def vb(mu):
        return attitude.rotvec_to_dcm(np.array([0.0, mu[0], mu[1]])).T @ v_v

    cols = mount_velocity_columns(vb(np.zeros(2)))
    for k in range(2):
        e = np.zeros(2)
        e[k] = 1e-6
        np.testing.assert_allclose(cols[:, k], (vb(e) - vb(-e)) / 2e-6, atol=1e-8)
    # the NHC rows: a yaw mount shows in the lateral velocity, a pitch mount in the vertical one
    assert cols[1, 1] == pytest.approx(-3.2) and cols[2, 0] == pytest.approx(3.2)


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.5), (0.1, -0.07, 2.4), (-0.3, 0.2, -2.9)])
def test_euler_mount_columns(rpy):
    c_vn = attitude.euler_to_dcm(*rpy)       # the vehicle's attitude (what GNSS measures)

    def z(mu):
        c_bn = c_vn @ attitude.rotvec_to_dcm(np.array([0.0, mu[0], mu[1]]))
        r, p, y = attitude.dcm_to_euler(c_bn)
        r0, p0, y0 = attitude.dcm_to_euler(c_vn)
        return np.array([p - p0, attitude.wrap_pi(y - y0)])

    H = h_euler(LAY, rpy[1], rpy[2], c_bn=c_vn)
    for k in range(2):
        e = np.zeros(2)
        e[k] = 1e-6
        np.testing.assert_allclose(H[:, PITCH_MU + k], (z(e) - z(-e)) / 2e-6, atol=1e-7)


def test_euler_latency_column():
    # yaw(t), pitch(t) of the trajectory: INS at t_rx - tau_hat against the reference at t_rx - tau
    t_rx, tau = 5.0, 0.04

    def ang(t):
        _, c = _trajectory(t)
        r, p, y = attitude.dcm_to_euler(c)
        return np.array([p, y])

    def z(dtau):
        d = ang(t_rx - tau - dtau) - ang(t_rx - tau)
        d[1] = attitude.wrap_pi(d[1])
        return d

    rates = (ang(t_rx - tau + 1e-6) - ang(t_rx - tau - 1e-6)) / 2e-6
    r, p, y = attitude.dcm_to_euler(_trajectory(t_rx - tau)[1])
    H = h_euler(LAY, p, y, tuple(rates))
    np.testing.assert_allclose(H[:, LAT0], (z(1e-5) - z(-1e-5)) / 2e-5, rtol=1e-6, atol=1e-9)
