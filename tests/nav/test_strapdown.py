"""Strapdown mechanisation against analytic cases with exact sensors."""

import math

import numpy as np
import pytest

from canav.nav import attitude, earth
from canav.nav.strapdown import Strapdown

LAT, LON, H = math.radians(-33.9), math.radians(151.2), 50.0


def test_stationary_on_rotating_earth_stays_put():
    # exact sensors of a tilted IMU at rest: w_ib^b = C_n^b w_ie^n, f^b = C_n^b (0, 0, -g)
    roll, pitch, yaw = math.radians(3.0), math.radians(-2.0), math.radians(40.0)
    c = attitude.euler_to_dcm(roll, pitch, yaw)
    w_b = c.T @ earth.earth_rate_ned(LAT)
    f_b = c.T @ np.array([0.0, 0.0, -earth.gravity(LAT, H)])
    ins = Strapdown(LAT, LON, H, np.zeros(3), attitude.euler_to_quat(roll, pitch, yaw))
    for _ in range(600):  # 60 s at 10 Hz
        ins.step(w_b, f_b, 0.1)
    assert np.max(np.abs(ins.vel)) < 1e-4
    d = earth.geodetic_difference_ned(ins.lat, ins.lon, ins.h, LAT, LON, H)
    assert np.max(np.abs(d)) < 2e-3
    r, p, y = ins.euler()
    assert abs(r - roll) < 1e-6 and abs(p - pitch) < 1e-6 and abs(attitude.wrap_pi(y - yaw)) < 1e-6


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_constant_rate_turn_on_the_spot(jitter):
    # level IMU at rest turning about the local vertical at 20 deg/s; the mean
    # rate of each interval includes the Earth rate seen by the rotating body
    omega = math.radians(20.0)
    psi0 = math.radians(10.0)
    g = earth.gravity(LAT, H)
    w_ie = earth.earth_rate_ned(LAT)
    ins = Strapdown(LAT, LON, H, np.zeros(3), attitude.euler_to_quat(0.0, 0.0, psi0))
    rng = np.random.default_rng(3)
    t = 0.0
    while t < 18.0:
        dt = 0.1 * (1.0 + jitter * (2 * rng.random() - 1))
        p0, p1 = psi0 + omega * t, psi0 + omega * (t + dt)
        # mean over the interval of R_z(psi)^T w_ie (w_ie has no east component)
        wx = w_ie[0] * (math.sin(p1) - math.sin(p0)) / (omega * dt)
        wy = w_ie[0] * (math.cos(p1) - math.cos(p0)) / (omega * dt)
        ins.step((wx, wy, omega + w_ie[2]), (0.0, 0.0, -g), dt)
        t += dt
    r, p, y = ins.euler()
    assert abs(attitude.wrap_pi(y - (psi0 + omega * t))) < 1e-6
    assert abs(r) < 1e-6 and abs(p) < 1e-6
    assert np.max(np.abs(ins.vel)) < 1e-4


def test_straight_line_acceleration_north():
    # level, heading north, a = 0.5 m/s^2 for 10 s from rest. Exact sensors:
    # f^n = dv/dt + (2 w_ie + w_en) x v - g^n, w_ib^b = w_ie + w_en (attitude fixed in n),
    # both linear in time over an interval, so the midpoint value is the interval mean.
    a = 0.5
    dt = 0.1
    ins = Strapdown(LAT, LON, H, np.zeros(3), attitude.euler_to_quat(0.0, 0.0, 0.0))
    for k in range(100):
        tm = (k + 0.5) * dt
        v = np.array([a * tm, 0.0, 0.0])
        lat_m = LAT + 0.5 * a * tm * tm / (earth.radii(LAT)[0] + H)
        w_ie = earth.earth_rate_ned(lat_m)
        w_en = earth.transport_rate_ned(lat_m, H, v)
        f_n = np.array([a, 0.0, 0.0]) + np.cross(2 * w_ie + w_en, v) - np.array([0, 0, earth.gravity(lat_m, H)])
        ins.step(w_ie + w_en, f_n, dt)
    assert abs(ins.vn - 5.0) < 1e-4 and abs(ins.ve) < 1e-4 and abs(ins.vd) < 1e-4
    d = earth.geodetic_difference_ned(ins.lat, ins.lon, ins.h, LAT, LON, H)
    assert abs(d[0] - 25.0) < 2e-3 and abs(d[1]) < 2e-3 and abs(d[2]) < 2e-3
    r, p, y = ins.euler()
    assert max(abs(r), abs(p), abs(attitude.wrap_pi(y))) < 1e-6


def test_mean_rate_sample_integrates_the_rotation_not_the_rate_at_its_end():
    # a fixed-axis rotation with a linearly rising rate: the sum of mean-rate
    # increments is exact, the rate at the end of each interval is not
    g = earth.gravity(LAT, H)
    alpha = math.radians(10.0)  # rad/s^2
    ins = Strapdown(LAT, LON, H, np.zeros(3), attitude.euler_to_quat(0.0, 0.0, 0.0))
    w_ie = earth.earth_rate_ned(LAT)
    dt = 0.1
    for k in range(20):
        t0, t1 = k * dt, (k + 1) * dt
        mean_rate = 0.5 * alpha * (t1 * t1 - t0 * t0) / dt
        # the body's Earth-rate components are second order over 2 s here (< 1e-8 rad)
        ins.step((w_ie[0], 0.0, mean_rate + w_ie[2]), (0.0, 0.0, -g), dt)
    yaw_true = 0.5 * alpha * 2.0 ** 2
    assert abs(attitude.wrap_pi(ins.euler()[2] - yaw_true)) < 1e-6


def test_bad_time_steps():
    ins = Strapdown(LAT, LON, H, np.zeros(3), attitude.euler_to_quat(0.0, 0.0, 0.0), gap_limit=0.5)
    g = earth.gravity(LAT, H)
    for bad in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError):
            ins.step((0.0, 0.0, 0.0), (0.0, 0.0, -g), bad)
    assert ins.step((0.0, 0.0, 0.0), (0.0, 0.0, -g), 0.1) is False
    assert ins.step((0.0, 0.0, 0.0), (0.0, 0.0, -g), 0.8) is True   # a gap is reported


def test_correct_applies_errors_with_the_documented_signs():
    # C(computed) = (I - [phi x]) C(true): correcting with phi must give back C(true)
    c_true = attitude.euler_to_dcm(0.05, -0.03, 1.2)
    phi = np.array([1e-3, -2e-3, 3e-3])
    c_comp = attitude.rotvec_to_dcm(-phi) @ c_true
    ins = Strapdown(LAT, LON, H, np.array([1.0, 2.0, 0.1]), attitude.dcm_to_quat(c_comp))
    ins.correct(phi, np.array([0.1, -0.2, 0.05]), np.array([1.0, -2.0, 0.5]))
    assert np.max(np.abs(ins.dcm() - c_true)) < 1e-9
    assert np.allclose(ins.vel, [0.9, 2.2, 0.05])
    d = earth.geodetic_difference_ned(ins.lat, ins.lon, ins.h, LAT, LON, H)
    assert np.allclose(d, [-1.0, 2.0, -0.5], atol=1e-6)


def test_solution_rates_and_acceleration_are_the_earth_and_transport_rate_formulas():
    """rate_nb and accel_ned (written out for speed) against earth_rate(),
    transport_rate(), the DCM and gravity, bit for bit."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = attitude.euler_to_quat(*rng.uniform(-1.0, 1.0, 3))
        ins = Strapdown(float(rng.uniform(-1.4, 1.4)), float(rng.uniform(-3, 3)), float(rng.uniform(-100, 3000)),
                        rng.normal(size=3) * 10.0, q)
        c = ins.dcm_rows()
        w, f = rng.normal(size=3), rng.normal(size=3) * 5.0
        ie, en = ins.earth_rate(), ins.transport_rate()
        inx, iny, inz = ie[0] + en[0], en[1], ie[2] + en[2]
        ref = [w[0] - (c[0] * inx + c[3] * iny + c[6] * inz), w[1] - (c[1] * inx + c[4] * iny + c[7] * inz),
               w[2] - (c[2] * inx + c[5] * iny + c[8] * inz)]
        assert list(ins.rate_nb(w, c)) == ref
        assert list(ins.accel_ned(f, c)) == [c[0] * f[0] + c[1] * f[1] + c[2] * f[2], c[3] * f[0] + c[4] * f[1] + c[5] * f[2],
                                             c[6] * f[0] + c[7] * f[1] + c[8] * f[2] + ins.gravity]
