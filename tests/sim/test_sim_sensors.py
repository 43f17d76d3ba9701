"""Sensor models: their error statistics match their configuration, outputs
are averages over the sampling interval, seeds reproduce runs, events
(outages, float spells, outliers, latency) appear where configured."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from canav.nav import earth
from canav.samples import FixMethod
from canav.sim.kinematics import TruthSeries
from canav.sim.sensors import (GnssConfig, GnssModel, ImuConfig, ImuModel, SpeedConfig,
                               SpeedModel)

DEG = math.pi / 180.0
LAT, LON, H = math.radians(-33.9), math.radians(151.2), 40.0


def synthetic_truth(t, w_ib=None, f_b=None, speed=None, ant=None) -> TruthSeries:
    """A TruthSeries with prescribed IMU quantities (others constant)."""
    n = len(t)
    z = np.zeros(n)
    w = np.zeros((n, 3)) if w_ib is None else w_ib
    f = np.tile([0.0, 0.0, -9.8], (n, 1)) if f_b is None else f_b
    lat, lon, h = (np.full(n, LAT), np.full(n, LON), np.full(n, H)) if ant is None else ant
    v3 = np.zeros((n, 3))
    return TruthSeries(t=t, lat=lat, lon=lon, h=h, vel_ned=v3, cp_lat=lat, cp_lon=lon, cp_h=h,
                       cp_vel_ned=v3, ant_lat=lat, ant_lon=lon, ant_h=h, ant_vel_ned=v3,
                       roll=z, pitch=z, yaw=z, w_nb=w, w_ib=w, f_b=f,
                       speed=z if speed is None else speed, north=z, east=z)


def test_ideal_imu_outputs_interval_averages():
    # w_z(t) = a t^2: the average over [t0, t1] is a (t1^3 - t0^3) / (3 (t1 - t0))
    t = np.arange(0.0, 20.0, 0.002)
    a = 0.01
    w = np.zeros((len(t), 3)); w[:, 2] = a * t * t
    f = np.tile([0.0, 0.0, -9.8], (len(t), 1)); f[:, 0] = np.sin(t)
    imu = ImuModel(ImuConfig(rate=10.0, errors=False, interval_jitter=0.2, stamp_delay_max=0.0),
                   np.random.default_rng(1))
    out = imu.process(synthetic_truth(t, w, f))
    times = np.array([s.t for s in out])
    t0 = np.concatenate([[0.0], times[:-1]])
    expect_w = a * (times ** 3 - t0 ** 3) / (3 * (times - t0))
    expect_f = (np.cos(t0) - np.cos(times)) / (times - t0)
    # the truth is integrated by the trapezoid rule on its 2 ms grid: the
    # average carries its error h^2 w''/12 (6.7e-9 rad/s here, 3.3e-7 m/s^2)
    h = 0.002
    np.testing.assert_allclose([s.gyro[2] for s in out], expect_w, rtol=0, atol=1.05 * h * h * 2 * a / 12)
    np.testing.assert_allclose([s.accel[0] for s in out], expect_f, rtol=0, atol=1.05 * h * h / 12)
    # irregular intervals within the configured jitter, mean near the nominal
    dt = np.diff(np.concatenate([[0.0], times]))
    assert np.all(dt >= 0.1 * 0.8 - 1e-12) and np.all(dt <= 0.1 * 1.2 + 1e-12)
    assert dt.std() > 0.005
    assert abs(dt.mean() - 0.1) < 0.003


def test_imu_errors_match_configuration():
    cfg = ImuConfig(rate=100.0, gyro_markov_sigma=0.0)
    t = np.arange(0.0, 60.0, 0.002)
    truth = synthetic_truth(t)
    biases, noise_g, noise_a = [], [], []
    for seed in range(8):
        imu = ImuModel(cfg, np.random.default_rng(seed))
        out = imu.process(truth)
        g = np.array([s.gyro for s in out])
        a = np.array([s.accel for s in out])
        e = imu.errors
        assert np.all(np.abs(e.gyro_bias) <= cfg.gyro_bias_max)
        assert np.all(np.abs(e.gyro_scale) <= cfg.gyro_scale_max)
        assert np.all(np.abs(e.accel_bias) <= cfg.accel_bias_max)
        # at rest (zero rate) the gyro mean is the bias
        np.testing.assert_allclose(g.mean(axis=0), e.gyro_bias, atol=5 * cfg.gyro_noise_density / math.sqrt(60))
        biases.append(e.gyro_bias)
        dt = np.diff(np.concatenate([[0.0], [s.t for s in out]]))
        noise_g.append((g - g.mean(axis=0)) * np.sqrt(dt)[:, None])
        noise_a.append((a - a.mean(axis=0)) * np.sqrt(dt)[:, None])
    # noise density from the samples: std * sqrt(dt); 8 x 6000 x 3 values
    assert np.std(np.concatenate(noise_g)) == pytest.approx(cfg.gyro_noise_density, rel=0.03)
    assert np.std(np.concatenate(noise_a)) == pytest.approx(cfg.accel_noise_density, rel=0.03)
    # biases spread over the +-0.4 deg/s interval (uniform: std = max / sqrt(3))
    b = np.concatenate(biases)
    assert np.std(b) == pytest.approx(cfg.gyro_bias_max / math.sqrt(3), rel=0.3)
    assert len({tuple(x) for x in biases}) == 8


def _noise_only(rate: float, **kw) -> ImuConfig:
    return ImuConfig(rate=rate, gyro_bias_max=0.0, gyro_markov_sigma=0.0, gyro_scale_max=0.0,
                     gyro_nonlinearity_max=0.0, gyro_misalignment_max=0.0, accel_bias_max=0.0,
                     accel_scale_max=0.0, accel_misalignment_max=0.0, stamp_delay_max=0.0, **kw)


def test_white_noise_is_one_process_whatever_the_rate():
    # The same seed at 10 Hz and at 100 Hz: the 10 Hz sample's noise over
    # [t_k-1, t_k] is the mean of the ten 100 Hz samples' noise over it (the
    # noise is one Wiener process averaged over each interval), so a 10 Hz /
    # 100 Hz comparison is paired. Without jitter the interval ends are grid
    # points of the path up to round-off in t / h (the bridge draws there have
    # a sigma of sqrt(h u) with u ~ 1e-12: ~3e-8 rad), so they agree to 1e-6 of
    # a noise whose sigma per 10 Hz sample is 8e-4 rad/s (gyro) / 6e-3 m/s^2.
    t = np.arange(0.0, 30.0, 0.002)
    truth = synthetic_truth(t)
    imu10 = ImuModel(_noise_only(10.0, interval_jitter=0.0), np.random.default_rng(5))
    imu100 = ImuModel(_noise_only(100.0, interval_jitter=0.0), np.random.default_rng(5))
    s10, s100 = imu10.process(truth), imu100.process(truth)
    n = len(s10)
    g10 = np.array([s.gyro for s in s10])
    g100 = np.array([s.gyro for s in s100])[: 10 * n].reshape(n, 10, 3).mean(axis=1)
    a10 = np.array([s.accel for s in s10])
    a100 = np.array([s.accel for s in s100])[: 10 * n].reshape(n, 10, 3).mean(axis=1)
    np.testing.assert_allclose(g10, g100, rtol=0, atol=1e-6)
    np.testing.assert_allclose(a10, a100, rtol=0, atol=1e-6)
    # and it is white: consecutive 100 Hz samples are uncorrelated
    g = np.array([s.gyro for s in s100])
    r = np.corrcoef(g[1:, 0], g[:-1, 0])[0, 1]
    assert abs(r) < 4.0 / math.sqrt(len(g))


def test_noise_does_not_depend_on_chunking():
    # jittered intervals (bridge draws between grid points): one chunk or many, the same samples
    t = np.arange(0.0, 20.0, 0.002)
    truth = synthetic_truth(t)
    cfg = ImuConfig(rate=100.0)
    whole = ImuModel(cfg, np.random.default_rng(9)).process(truth)
    imu = ImuModel(cfg, np.random.default_rng(9))
    parts = []
    for a in range(0, len(t), 1234):
        sub = synthetic_truth(t[a:a + 1235])
        parts += imu.process(sub)
    assert len(parts) == len(whole)
    # (the truth's running integral differs across chunk joins by round-off, ~1e-11)
    np.testing.assert_allclose([s.gyro for s in parts], [s.gyro for s in whole], rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.accel for s in parts], [s.accel for s in whole], rtol=0, atol=1e-9)


def test_gyro_sensitivity_error_and_misalignment_scale_a_turn():
    # constant yaw rate of 17 deg/s: the measured mean minus the bias differs
    # from the truth by the sensitivity error (at most 6 %) plus the
    # non-linearity (0.3 % of full scale) on z and the axis misalignment on x, y
    cfg = ImuConfig(rate=10.0, gyro_markov_sigma=0.0)
    t = np.arange(0.0, 60.0, 0.002)
    w = np.zeros((len(t), 3)); w[:, 2] = 17 * DEG
    for seed in range(5):
        imu = ImuModel(cfg, np.random.default_rng(seed))
        g = np.array([s.gyro for s in imu.process(synthetic_truth(t, w))]).mean(axis=0)
        g -= imu.errors.gyro_bias
        rel = g[2] / (17 * DEG) - 1.0
        assert abs(rel) <= cfg.gyro_scale_max + cfg.gyro_nonlinearity_max * 17 / 150 + 0.003
        assert abs(rel - imu.errors.gyro_scale[2]) < 0.004   # the drawn sensitivity error shows
        assert np.all(np.abs(g[:2]) <= 17 * DEG * cfg.gyro_misalignment_max * 1.05 + 0.01 * DEG)


def test_gauss_markov_bias_variation_statistics():
    cfg = ImuConfig(rate=10.0, gyro_markov_sigma=0.05 * DEG, gyro_markov_tau=2.0,
                    gyro_noise_density=0.0, gyro_bias_max=0.0, interval_jitter=0.0)
    t = np.arange(0.0, 2000.0, 0.01)
    imu = ImuModel(cfg, np.random.default_rng(4))
    g = np.array([s.gyro for s in imu.process(synthetic_truth(t))])
    x = g[:, 0]
    assert np.std(x) == pytest.approx(cfg.gyro_markov_sigma, rel=0.1)
    lag1 = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-0.1 / 2.0), abs=0.01)
    # the recorded true bias is what the samples contain (no other noise here)
    _, b = imu.gyro_bias_history()
    np.testing.assert_allclose(b, g, atol=1e-12)


def test_chunked_processing_reproduces_one_chunk():
    t = np.arange(0.0, 30.0, 0.002)
    w = np.zeros((len(t), 3)); w[:, 2] = 0.1 * np.sin(t)
    truth = synthetic_truth(t, w)
    whole = ImuModel(ImuConfig(rate=100.0), np.random.default_rng(9)).process(truth)
    m = ImuModel(ImuConfig(rate=100.0), np.random.default_rng(9))
    parts = []
    for a in range(0, len(t), 487):
        parts += m.process(truth.select(slice(max(0, a - 1), a + 487)))
    assert len(parts) == len(whole)
    np.testing.assert_allclose([s.t for s in parts], [s.t for s in whole], atol=1e-12)
    np.testing.assert_allclose([s.gyro for s in parts], [s.gyro for s in whole], atol=1e-9)


def _gnss_run(cfg, seconds=600.0, seed=3):
    t = np.arange(0.0, seconds, 0.01)
    model = GnssModel(cfg, np.random.default_rng(seed))
    fixes = model.process(synthetic_truth(t))
    err = np.array([earth.geodetic_difference_ned(f.lat, f.lon, f.height, LAT, LON, H) for f in fixes])
    return fixes, err, model


def test_gnss_noise_matches_configuration():
    cfg = GnssConfig(correlated_tau=2.0)
    fixes, err, _ = _gnss_run(cfg, 1200.0)
    expect_h = math.hypot(cfg.white_std, cfg.correlated_std)
    assert np.std(err[:, 0]) == pytest.approx(expect_h, rel=0.08)
    assert np.std(err[:, 1]) == pytest.approx(expect_h, rel=0.08)
    assert np.std(err[:, 2]) == pytest.approx(expect_h * cfg.vertical_factor, rel=0.08)
    assert all(f.method == FixMethod.RTK_FIXED for f in fixes)
    # 10 Hz epochs on whole tenths, UTC time of fix from the epoch
    tm = np.array([f.t_meas for f in fixes])
    np.testing.assert_allclose(np.diff(tm), 0.1, atol=1e-9)
    assert fixes[0].time_of_fix == pytest.approx(cfg.utc_offset + fixes[0].t_meas)


def test_gnss_outage_float_outlier_latency():
    cfg = GnssConfig(outages=((100.0, 10.0),), float_spells=((200.0, 30.0),),
                     outliers=((300.0, 1.0),), latency=0.05, latency_jitter=0.002)
    fixes, err, _ = _gnss_run(cfg, 400.0)
    tm = np.array([f.t_meas for f in fixes])
    assert not np.any((tm >= 100.0) & (tm < 110.0))
    assert np.any(np.abs(tm - 99.9) < 1e-9) and np.any(np.abs(tm - 110.0) < 1e-9)
    flt = np.array([f.method == FixMethod.RTK_FLOAT for f in fixes])
    np.testing.assert_array_equal(flt, (tm >= 200.0) & (tm < 230.0))
    assert np.std(err[flt, 0]) == pytest.approx(math.hypot(cfg.float_std, 0.011), rel=0.2)
    horiz = np.hypot(err[:, 0], err[:, 1])
    big = np.nonzero((horiz > 0.5) & ~flt)[0]
    assert len(big) == 1 and abs(tm[big[0]] - 300.0) < 0.1 + 1e-9
    assert horiz[big[0]] == pytest.approx(1.0, abs=0.1)
    lat = np.array([f.t - f.t_meas for f in fixes])
    assert np.all(lat >= 0.05 - 1e-12) and np.all(lat <= 0.052 + 1e-12)
    # without t_meas reporting the fix claims to be valid when received
    cfg2 = dataclasses.replace(cfg, report_t_meas=False)
    fixes2, _, _ = _gnss_run(cfg2, 50.0)
    assert all(f.t_meas == f.t for f in fixes2)
    assert fixes2[0].time_of_fix == pytest.approx(cfg.utc_offset + 0.1)


def test_wheel_speed_scale_direction_and_resolution():
    t = np.arange(0.0, 60.0, 0.002)
    v = np.where(t < 30.0, 2.5, -1.0)
    cfg = SpeedConfig(enabled=True, scale_max=0.03, noise_std=0.0)
    m = SpeedModel(cfg, np.random.default_rng(5))
    out = m.process(synthetic_truth(t, speed=v))
    assert abs(m.scale) <= 0.03
    sp = np.array([s.speed for s in out])
    d = np.array([s.direction for s in out])
    ts = np.array([s.t for s in out]) - cfg.delay
    np.testing.assert_allclose(sp[ts < 29.9], round(2.5 * (1 + m.scale) / 0.001) * 0.001, atol=1e-12)
    assert np.all(d[ts < 29.9] == 1) and np.all(d[ts > 30.1] == -1)
    assert np.all(sp >= 0.0)
    np.testing.assert_allclose(sp / 0.001, np.round(sp / 0.001), atol=1e-6)
