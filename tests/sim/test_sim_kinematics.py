"""Kinematic consistency of the simulator: error-free IMU samples, integrated
by an independent strapdown written here, must reproduce the truth.

The strapdown below is deliberately simple and separate from canav.nav: a
quaternion attitude update with the navigation frame's rotation (Earth rate
and transport rate), a velocity update with gravity and Coriolis, and
position in geodetic coordinates. The simulator's IMU outputs the average
rate and specific force over each interval (delta-angle/dt, delta-v/dt), so
the update uses gyro*dt as the rotation increment and rotates the velocity
increment by half of it and by half of the navigation frame's rotation
(first-order rotation compensation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from canav.nav import attitude, earth
from canav.samples import ImuSample
from canav.sim.kinematics import dcm_from_euler_arrays
from canav.sim.scenario import scenario, simulate
from canav.sim.sensors import GnssConfig, ImuConfig


def _ideal(rate, jitter):
    imu = ImuConfig(rate=rate, errors=False, interval_jitter=jitter, stamp_delay_max=0.0)
    cfg = scenario("paper", passes=2, pass_length=120.0, stationary_time=10.0, imu_rate=rate)
    return simulate(cfg.replace(imu=imu, gnss=GnssConfig(errors=False)))


def _q(v):
    a = np.linalg.norm(v)
    if a < 1e-14:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]])
    s = math.sin(a / 2) / a
    return np.array([math.cos(a / 2), s * v[0], s * v[1], s * v[2]])


def _qmul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw])


def _qdcm(q):
    w, x, y, z = q
    return np.array([[w*w + x*x - y*y - z*z, 2*(x*y - w*z), 2*(x*z + w*y)],
                     [2*(x*y + w*z), w*w - x*x + y*y - z*z, 2*(y*z - w*x)],
                     [2*(x*z - w*y), 2*(y*z + w*x), w*w - x*x - y*y + z*z]])


def _strapdown(run, t_start, t_stop):
    imu = [s for s in run.samples if isinstance(s, ImuSample) and t_start <= s.t <= t_stop]
    tr = run.truth.at(imu[0].t)
    lat, lon, h = float(tr.lat), float(tr.lon), float(tr.h)
    v = np.array(tr.vel_ned, dtype=float)
    c0 = attitude.euler_to_dcm(float(tr.roll), float(tr.pitch), float(tr.yaw))
    q = attitude.dcm_to_quat(c0)
    t_prev = imu[0].t
    worst_pos, worst_att = 0.0, 0.0
    truth_all = run.truth.at(np.array([s.t for s in imu]))
    for k, s in enumerate(imu[1:], start=1):
        dt = s.t - t_prev
        t_prev = s.t
        rm = earth.A * (1 - earth.E2) / (1 - earth.E2 * math.sin(lat) ** 2) ** 1.5
        rn = earth.A / math.sqrt(1 - earth.E2 * math.sin(lat) ** 2)
        w_ie = earth.OMEGA_IE * np.array([math.cos(lat), 0.0, -math.sin(lat)])
        w_en = np.array([v[1] / (rn + h), -v[0] / (rm + h), -v[1] * math.tan(lat) / (rn + h)])
        dth = s.gyro * dt
        dvb = s.accel * dt
        c_old = _qdcm(q)
        # velocity increment in n: rotate by half the body rotation and half the
        # navigation frame's rotation over the interval
        dv_n = c_old @ (dvb + 0.5 * np.cross(dth, dvb)) - 0.5 * np.cross((w_ie + w_en) * dt, c_old @ dvb)
        g = np.array([0.0, 0.0, earth.gravity(lat, h)])
        # predict the mid-interval velocity for the Coriolis term
        v_mid = v + 0.5 * (dv_n + (g - np.cross(2 * w_ie + w_en, v)) * dt)
        v_new = v + dv_n + (g - np.cross(2 * w_ie + w_en, v_mid)) * dt
        q = _qmul(_q(-(w_ie + w_en) * dt), _qmul(q, _q(dth)))
        q = q / np.linalg.norm(q)
        vm = 0.5 * (v + v_new)
        lat += vm[0] / (rm + h) * dt
        lon += vm[1] / ((rn + h) * math.cos(lat)) * dt
        h -= vm[2] * dt
        v = v_new
        tr = truth_all.select(k)
        d = earth.geodetic_difference_ned(lat, lon, h, float(tr.lat), float(tr.lon), float(tr.h))
        worst_pos = max(worst_pos, float(np.linalg.norm(d)))
        c_true = attitude.euler_to_dcm(float(tr.roll), float(tr.pitch), float(tr.yaw))
        err = attitude.quat_to_rotvec(attitude.dcm_to_quat(_qdcm(q) @ c_true.T))
        worst_att = max(worst_att, float(np.linalg.norm(err)))
    return worst_pos, worst_att


@pytest.fixture(scope="module")
def run100():
    return _ideal(100.0, 0.05)


@pytest.fixture(scope="module")
def run10():
    return _ideal(10.0, 0.1)


def _turn_window(run):
    # from 20 s before the first headland turn to 30 s after the second pass starts
    t_end_pass0 = run.pass_times[0][1]
    t_start_pass1 = run.pass_times[1][0]
    assert t_start_pass1 - t_end_pass0 > 5.0     # a real turn lies in the window
    return t_end_pass0 - 40.0, t_start_pass1 + 40.0


def test_strapdown_100hz_reproduces_truth_through_a_headland_turn(run100):
    t0, t1 = _turn_window(run100)
    yaw_rate = run100.truth.at(np.arange(t0, t1, 0.01)).w_nb[:, 2]
    assert np.degrees(np.max(np.abs(yaw_rate))) > 15.0
    pos, att = _strapdown(run100, t0, t1)
    # second-order integration errors only: < 2 mm over ~95 s
    assert pos < 0.002, pos
    assert math.degrees(att) < 0.001, math.degrees(att)


def test_strapdown_10hz_reproduces_truth_through_a_headland_turn(run10):
    t0, t1 = _turn_window(run10)
    pos, att = _strapdown(run10, t0, t1)
    # the same algorithm at 10 Hz: its second-order errors are 100x larger
    assert pos < 0.05, pos
    assert math.degrees(att) < 0.001, math.degrees(att)


def test_strapdown_from_standstill_includes_earth_rate(run100):
    # over the stationary start the gyro measures exactly the Earth rate in
    # body axes and the accelerometers minus gravity; integrating them keeps
    # the vehicle in place
    pos, att = _strapdown(run100, 0.0, 9.5)
    assert pos < 1e-3
    assert att < 1e-7
    s = next(x for x in run100.samples if isinstance(x, ImuSample))
    assert np.linalg.norm(s.gyro) == pytest.approx(earth.OMEGA_IE, rel=1e-6)
    tr = run100.truth.at(s.t)
    assert np.linalg.norm(s.accel) == pytest.approx(earth.gravity(float(tr.lat), float(tr.h)), rel=1e-9)


def test_rates_are_the_derivative_of_the_attitude(run100):
    tr = run100.truth
    c = dcm_from_euler_arrays(tr.roll, tr.pitch, tr.yaw)
    dt = tr.t[1] - tr.t[0]
    # C^T dC/dt = [w_nb x] by central differences
    cdot = (c[2:] - c[:-2]) / (2 * dt)
    om = np.einsum("nji,njk->nik", c[1:-1], cdot)
    w = np.stack([om[:, 2, 1], om[:, 0, 2], om[:, 1, 0]], axis=1)
    assert np.max(np.abs(w - tr.w_nb[1:-1])) < 2e-4


def test_vectorised_dcm_matches_attitude_library():
    rng = np.random.default_rng(3)
    e = rng.uniform([-1, -1.5, 0], [1, 1.5, 6.28], (20, 3))
    c = dcm_from_euler_arrays(e[:, 0], e[:, 1], e[:, 2])
    for i in range(20):
        np.testing.assert_allclose(c[i], attitude.euler_to_dcm(*e[i]), atol=1e-15)


def test_lever_arm_geometry(run100):
    tr = run100.truth
    cfg = run100.config
    for i in range(0, len(tr.t), 4001):
        c = attitude.euler_to_dcm(float(tr.roll[i]), float(tr.pitch[i]), float(tr.yaw[i]))
        for lever, (la, lo, hh) in ((cfg.antenna_lever, (tr.ant_lat, tr.ant_lon, tr.ant_h)),
                                    (cfg.imu_lever, (tr.lat, tr.lon, tr.h))):
            d = earth.geodetic_difference_ned(float(la[i]), float(lo[i]), float(hh[i]),
                                              float(tr.cp_lat[i]), float(tr.cp_lon[i]), float(tr.cp_h[i]))
            np.testing.assert_allclose(d, c @ np.asarray(lever), atol=1e-6)


def test_control_point_follows_terrain_and_has_no_side_slip(run100):
    tr = run100.truth
    for i in range(0, len(tr.t), 997):
        c = attitude.euler_to_dcm(float(tr.roll[i]), float(tr.pitch[i]), float(tr.yaw[i]))
        vb = c.T @ tr.cp_vel_ned[i]
        assert abs(vb[1]) < 1e-9 and abs(vb[2]) < 1e-9
        assert vb[0] == pytest.approx(tr.speed[i], abs=1e-9)
    # ground height under the control point is the terrain height
    np.testing.assert_allclose(tr.cp_h, run100.terrain.height(tr.north, tr.east), atol=1e-9)
