"""Kinematic bicycle model: circles of the commanded curvature, actuator lag
and limits, chunked truth that the same sensor models accept."""

from __future__ import annotations

import math

import numpy as np
import pytest

from canav.samples import ImuSample
from canav.sim.kinematics import Terrain, TruthSeries
from canav.sim.scenario import SensorSuite, scenario
from canav.sim.sensors import ImuConfig
from canav.sim.vehicle import BicycleVehicle, VehicleConfig

LAT, LON = math.radians(-33.9), math.radians(151.2)


def _vehicle(terrain=None, **kw):
    return BicycleVehicle(VehicleConfig(**kw), terrain or Terrain(h0=40.0), LAT, LON,
                          (0.5, 0.0, -1.0), (1.5, 0.0, -3.0), yaw=0.3, speed=2.0)


def test_constant_curvature_drives_a_circle_of_that_radius():
    v = _vehicle()
    kappa = 0.1
    parts = [v.step(kappa, 0.1, 2.0) for _ in range(400)]
    tr = TruthSeries.concatenate(parts)
    m = tr.t > 10.0          # steering settled
    n, e = tr.north[m], tr.east[m]
    # least-squares circle fit (Kasa): n^2 + e^2 = 2 a n + 2 b e + c
    A = np.stack([2 * n, 2 * e, np.ones_like(n)], axis=1)
    a, b, c = np.linalg.lstsq(A, n * n + e * e, rcond=None)[0]
    r = math.sqrt(c + a * a + b * b)
    assert r == pytest.approx(1.0 / kappa, rel=1e-3)
    assert v.curvature == pytest.approx(kappa, rel=1e-6)
    # positive curvature turns right (clockwise seen from above: yaw increases)
    assert np.all(np.diff(np.unwrap(tr.yaw[m])) > 0)
    # yaw rate = v kappa on the circle
    np.testing.assert_allclose(tr.w_nb[m, 2], 2.0 * kappa, rtol=1e-6)


def test_steering_lag_and_limits():
    tau, rate = 0.2, math.radians(35.0)
    v = _vehicle(steer_tau=tau, max_steer_rate=rate, max_steer=math.radians(40.0))
    # a small step: first-order lag (rate limit not reached): 63 % after tau
    target = math.atan(2.8 * 0.01)
    v.step(0.01, tau, 2.0)
    assert v.steer == pytest.approx(target * (1 - math.exp(-1)), rel=0.02)
    # a large step: the rate limit holds
    v2 = _vehicle(steer_tau=tau, max_steer_rate=rate)
    v2.step(0.3, 0.5, 2.0)
    assert v2.steer == pytest.approx(rate * 0.5, rel=0.02)
    # beyond the angle limit: clipped
    v3 = _vehicle()
    for _ in range(50):
        v3.step(10.0, 0.1, 1.0)
    assert v3.steer == pytest.approx(math.radians(40.0))
    with pytest.raises(ValueError):
        v3.step(float("nan"), 0.1)


def test_speed_follows_command_with_acceleration_limit():
    v = _vehicle(max_accel=0.5)
    v.step(0.0, 1.0, 4.0)
    assert v.speed == pytest.approx(2.5, abs=1e-9)       # 2.0 + 0.5 m/s^2 * 1 s
    for _ in range(30):
        v.step(0.0, 1.0, 4.0)
    assert v.speed == pytest.approx(4.0, abs=1e-3)


def test_chunks_tile_time_and_feed_the_sensor_models():
    terrain = Terrain.rolling(4.0, 7, 40.0)
    v = _vehicle(terrain)
    cfg = scenario("paper", seed=2, imu_rate=100.0).replace(imu=ImuConfig(errors=False, interval_jitter=0.0,
                                                                            stamp_delay_max=0.0))
    suite = SensorSuite(cfg)
    parts, samples = [], []
    for k in range(300):
        tr = v.step(0.05 * math.sin(0.02 * k), 0.1, 2.5)
        parts.append(tr)
        samples += suite.process(tr)
    tr = TruthSeries.concatenate(parts)
    dt = np.diff(tr.t)
    np.testing.assert_allclose(dt, 0.002, atol=1e-9)
    imu = [s for s in samples if isinstance(s, ImuSample)]
    assert len(imu) == pytest.approx(300 * 0.1 * 100, abs=1)
    # the ideal IMU's yaw rate is the average of the truth over each interval
    t = np.array([s.t for s in imu])
    wz = np.array([s.gyro[2] for s in imu])
    truth_mid = np.interp(t - 0.005, tr.t, tr.w_ib[:, 2])
    assert np.max(np.abs(wz - truth_mid)) < 1e-4
    # the rear axle has no side slip on the terrain
    from canav.nav import attitude
    for i in range(0, len(tr.t), 1111):
        c = attitude.euler_to_dcm(tr.roll[i], tr.pitch[i], tr.yaw[i])
        vb = c.T @ tr.cp_vel_ned[i]
        assert abs(vb[1]) < 1e-9 and abs(vb[2]) < 1e-9
