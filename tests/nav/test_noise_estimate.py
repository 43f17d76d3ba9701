"""canav.nav.noise_estimate against known analytic cases and simulated noise."""

import math

import numpy as np
import pytest

from canav.nav import attitude
from canav.nav.noise_estimate import (StationaryNoiseMeter, allan_deviation, fit_allan, mount_from_two_stands,
                                      stationary_segments)

DEG = math.pi / 180.0


def test_allan_deviation_of_white_noise_is_the_density_over_sqrt_tau():
    rng = np.random.default_rng(3)
    dt, n_density = 0.01, 0.02 * DEG
    x = rng.standard_normal((60000, 3)) * n_density / math.sqrt(dt)
    taus, ad = allan_deviation(x, dt)
    # white noise: sigma(tau) = N / sqrt(tau) (IEEE 952); each axis within 10 % up to tau = 2 s
    # (the estimate's own relative sigma there is about 1 / sqrt(600 s / 2 s) = 6 %)
    sel = taus <= 2.0
    assert np.all(np.abs(ad[sel] * np.sqrt(taus[sel])[:, None] / n_density - 1.0) < 0.1)
    for k in range(3):
        assert fit_allan(taus, ad[:, k]).random_walk == pytest.approx(n_density, rel=0.05)


def test_allan_bias_instability_of_a_random_walk_floor():
    # white noise + a constant: the Allan deviation ignores the constant
    rng = np.random.default_rng(4)
    x = 0.3 + rng.standard_normal(20000) * 0.1
    t1, a1 = allan_deviation(x, 0.1)
    t2, a2 = allan_deviation(x - 0.3, 0.1)
    np.testing.assert_allclose(a1, a2, rtol=1e-9, atol=1e-12)


def _stationary_then_moving(rng, n_density_g, n_density_a, dt=0.01, t_rest=40.0, t_move=30.0, vib=0.0):
    n1, n2 = int(t_rest / dt), int(t_move / dt)
    t = np.arange(n1 + n2) * dt
    g = rng.standard_normal((n1 + n2, 3)) * n_density_g / math.sqrt(dt)
    a = rng.standard_normal((n1 + n2, 3)) * n_density_a / math.sqrt(dt) + np.array([0.0, 0.0, -9.81])
    if vib:
        # an engine harmonic at 37 Hz (aliased to 37 Hz at 100 Hz sampling): RMS vib per axis
        g += vib * math.sqrt(2.0) * np.sin(2 * math.pi * 37.0 * t)[:, None] * np.array([1.0, 0.7, 0.5])
    # driving: a slalom in yaw and a longitudinal acceleration
    tm = t[n1:] - t[n1]
    g[n1:, 2] += 10 * DEG * np.sin(2 * math.pi * tm / 8.0)
    a[n1:, 0] += 0.8 * np.sin(2 * math.pi * tm / 11.0)
    return t, g, a, n1


def test_stationary_segments_find_the_stand_and_not_the_drive():
    rng = np.random.default_rng(5)
    t, g, a, n1 = _stationary_then_moving(rng, 0.05 * DEG, 0.005, vib=1.5 * DEG)
    segs = stationary_segments(t, g, a, min_length=10.0)
    assert len(segs) == 1
    i0, i1 = segs[0]
    assert i1 <= n1 and t[i1 - 1] - t[i0] > 30.0


def test_meter_measures_the_noise_with_vibration_within_5_percent():
    rng = np.random.default_rng(6)
    dt = 0.01
    vib = 1.0 * DEG
    t, g, a, n1 = _stationary_then_moving(rng, 0.05 * DEG, 0.005, vib=vib)
    m = StationaryNoiseMeter()
    for i in range(len(t)):
        if i % 10 == 0:
            m.speed_hint(t[i], 0.0 if i < n1 else 2.0)
        m.add(t[i], g[i], a[i])
    r = m.result()
    assert r is not None and r.samples > 0.8 * 38 / dt
    expect_g = np.sqrt((0.05 * DEG) ** 2 / dt + (vib * np.array([1.0, 0.7, 0.5])) ** 2)
    np.testing.assert_allclose(r.gyro_std, expect_g, rtol=0.05)
    np.testing.assert_allclose(r.accel_density, 0.005, rtol=0.05)
    assert r.dt == pytest.approx(dt, rel=1e-6)


@pytest.mark.parametrize("hint_rate", [1.0, 4.0, 10.0])
def test_meter_measures_at_every_gnss_rate(hint_rate):
    """The speed hints come with the fixes: at 1 Hz each is about 1 s old when the
    next arrives (a fix's frames, the receiver's latency), and a fixed 1 s timeout
    read every sample as "no recent hint": nothing was measured. The stand (40 s)
    is measured at every rate, the drive never."""
    rng = np.random.default_rng(7)
    dt = 0.01
    t, g, a, n1 = _stationary_then_moving(rng, 0.05 * DEG, 0.005)
    m = StationaryNoiseMeter()
    step = 1.0 / hint_rate
    t_next = 0.0
    for i in range(len(t)):
        if t[i] >= t_next:
            # the hint arrives 0-60 ms after its fix (jitter): intervals a little over or under 1 / rate
            m.speed_hint(t[i] + 0.06 * rng.uniform(), 0.0 if i < n1 else 2.0)
            t_next += step
        m.add(t[i], g[i], a[i])
    r = m.result()
    assert r is not None and r.samples > 0.8 * 35 / dt
    assert r.samples < n1                               # nothing of the drive
    np.testing.assert_allclose(r.accel_density, 0.005, rtol=0.05)


def test_meter_a_pause_of_the_hints_restarts_the_guard():
    """1 Hz hints at rest, then none for 4 s (more than 2.5 intervals of the rate before
    it): the stand's guard starts again at the next hint, judged on the 1 Hz rate and
    not on the 4 s pause itself."""
    m = StationaryNoiseMeter()
    for k in range(10):
        m.speed_hint(float(k), 0.0)
    assert m.moving(9.5) is False
    m.speed_hint(13.0, 0.0)                       # after the pause
    assert m.moving(13.2) is None                 # in the guard again
    assert m.moving(13.0 + m.guard_time + 0.01) is False


def test_meter_without_speed_hints_measures_nothing():
    m = StationaryNoiseMeter()
    for i in range(2000):
        m.add(i * 0.01, (0.0, 0.0, 0.0), (0.0, 0.0, -9.8))
    assert m.result() is None


@pytest.mark.parametrize("mount,slope", [((2.0, -1.5), (3.0, 4.0)), ((-0.7, 0.4), (-6.0, 2.0)),
                                         ((0.0, 0.0), (5.0, -5.0))])
def test_two_stands_separate_mount_from_slope(mount, slope):
    rm, pm = mount[0] * DEG, mount[1] * DEG
    ym = 1.2 * DEG
    # the vehicle stands on a slope, then turned by 180 deg on it
    c_vn1 = attitude.euler_to_dcm(slope[0] * DEG, slope[1] * DEG, 0.3)
    n_plane = c_vn1 @ np.array([0.0, 0.0, 1.0])
    # turn about the plane normal by 180 deg: C_v2^n = R_n(pi) C_v1^n
    rot = 2.0 * np.outer(n_plane, n_plane) - np.eye(3)
    c_vn2 = rot @ c_vn1
    c_bv = attitude.euler_to_dcm(rm, pm, ym)
    f_n = np.array([0.0, 0.0, -9.81])
    f1 = c_bv.T @ c_vn1.T @ f_n
    f2 = c_bv.T @ c_vn2.T @ f_n
    cal = mount_from_two_stands(f1, f2, ym)
    assert cal.mount_roll == pytest.approx(rm, abs=1e-9)
    assert cal.mount_pitch == pytest.approx(pm, abs=1e-9)
    assert cal.residual < 1e-9


def test_vibration_level_ratio_follows_the_amplitude_not_the_motion():
    from canav.nav.noise_estimate import VibrationLevel
    rng = np.random.default_rng(8)
    vl = VibrationLevel()
    dt = 0.01
    t = 0.0
    for k in range(6000):
        t += dt
        moving = k >= 3000
        amp = 2.0 if moving else 1.0                      # the engine under load: twice the amplitude
        vib = amp * DEG * math.sin(2 * math.pi * 37.0 * t + 0.2) + amp * 0.3 * DEG * rng.standard_normal()
        # driving: a slow slalom of 10 deg/s (motion, not noise)
        w = vib + (10 * DEG * math.sin(2 * math.pi * t / 6.0) if moving else 0.0)
        vl.add(t, dt, (w, 0.5 * w, 0.2 * w), (0.1 * w, 0.0, 0.0), moving)
    g, a = vl.ratio()
    assert g == pytest.approx(4.0, rel=0.1) and a == pytest.approx(4.0, rel=0.1)


def test_vibration_level_needs_a_fast_imu():
    from canav.nav.noise_estimate import VibrationLevel
    vl = VibrationLevel()
    for k in range(2000):
        vl.add(k * 0.1, 0.1, (0.0, 0.0, 0.0), (0.0, 0.0, -9.8), k > 1000)
    assert vl.ratio() is None


def test_innovation_scaler_recovers_an_understated_r_and_keeps_a_right_one():
    from canav.nav.adaptive_noise import InnovationScaler
    rng = np.random.default_rng(9)
    for true_scale, expect in ((4.0, 4.0), (1.0, 1.0), (0.3, 1.0), (50.0, 10.0)):
        sc = InnovationScaler(window=30.0, max_scale=10.0)
        r, hph = 1e-4, 2e-5
        for k in range(3000):
            z = rng.standard_normal(3) * math.sqrt(hph + true_scale * r)
            r_used = r * sc.scale
            sc.add(k * 0.1, z, np.full(3, hph + r_used), np.full(3, r_used), np.full(3, r))
        assert sc.scale == pytest.approx(expect, rel=0.15)
