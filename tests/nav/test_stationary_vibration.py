"""The stationary detector on a vibrating IMU (issue 10 item 1): its std thresholds
follow the noise measured at rest, and a smooth pull-away still ends the rest.
Checked against the samples' own truth (the simulated motion)."""

from __future__ import annotations

import math

import numpy as np

from canav.nav.alignment import AlignmentConfig
from canav.nav.stationary import StationaryDetector
from canav.samples import ImuSample

G = 9.80665
FS = 100.0


def vibrating(n, t0=0.0, seed=0, gain=1.0, accel_x=None):
    """Samples of a level IMU at rest with engine-like vibration: a 27 Hz tone and
    white noise, 2 deg/s and 0.35 m/s^2 RMS per axis at idle (x gain); accel_x(t)
    adds a forward acceleration (the truth of a pull-away)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = t0 + k / FS
        tone = math.sqrt(2.0) * math.sin(2 * math.pi * 27.0 * t + 0.3)
        g = gain * math.radians(2.0) * (0.8 * tone + 0.6 * rng.standard_normal(3))
        a = gain * 0.35 * (0.8 * tone + 0.6 * rng.standard_normal(3))
        f = np.array([0.0, 0.0, -G]) + a
        if accel_x is not None:
            f[0] += accel_x(t)
        out.append(ImuSample(t, g, f))
    return out


def detector():
    cfg = AlignmentConfig()
    cfg.gravity = G
    return StationaryDetector(cfg)


def measured_std(samples):
    g = np.array([s.gyro for s in samples])
    a = np.array([s.accel for s in samples])
    return g.std(axis=0), a.std(axis=0)


def test_idling_imu_is_not_at_rest_with_the_datasheet_thresholds():
    d = detector()
    flags = [d.update(s) for s in vibrating(500)]
    assert not any(flags)


def test_thresholds_follow_the_measured_vibration():
    calib = vibrating(3000, seed=1)          # the stand GNSS said was a stand
    d = detector()
    d.follow_noise(*measured_std(calib))
    assert d.gyro_std_max > AlignmentConfig().gyro_std_max
    flags = [d.update(s) for s in vibrating(1000, t0=100.0, seed=2)]
    assert np.mean(flags[150:]) > 0.99       # at rest once the window is full
    # working load: the vibration doubles and the vehicle is not taken for at rest
    d2 = detector()
    d2.follow_noise(*measured_std(calib))
    flags = [d2.update(s) for s in vibrating(1000, t0=200.0, seed=3, gain=2.0)]
    assert not any(flags)


def test_thresholds_never_fall_below_the_configured_ones():
    d = detector()
    d.follow_noise(np.full(3, 1e-6), np.full(3, 1e-6))
    cfg = AlignmentConfig()
    assert d.gyro_std_max == cfg.gyro_std_max and d.accel_std_max == cfg.accel_std_max
    d.follow_noise([math.nan] * 3, [0.1] * 3)          # non-finite: unchanged
    assert d.gyro_std_max == cfg.gyro_std_max


def _pull_away(t_start, a_peak=1.5, dur=6.0):
    def ax(t):
        u = (t - t_start) / dur
        if u <= 0.0:
            return 0.0
        u = min(u, 1.0)
        return a_peak * 16.0 * u * u * (1.0 - u) * (1.0 - u)     # smooth, zero slope at the start
    return ax


def _speed(ax, t, dt=1.0 / FS):
    return sum(ax(t0) for t0 in np.arange(0.0, t, dt)) * dt


def test_smooth_pull_away_ends_the_rest():
    """The window's std and |mean f| barely change in a smooth pull-away (1.5 m/s^2
    forward changes |f| by 0.11 m/s^2): the drift of the window's mean ends the rest
    while the truth speed is still below 0.3 m/s (the ZUPT's own speed limit)."""
    t_start = 20.0
    ax = _pull_away(t_start)
    d = detector()
    d.follow_noise(*measured_std(vibrating(3000, seed=1)))
    samples = vibrating(3000, seed=4, accel_x=ax)
    flags = np.array([d.update(s) for s in samples])
    t = np.array([s.t for s in samples])
    assert flags[(t > 5.0) & (t < t_start)].all()
    t_end = t[(t >= t_start) & ~flags][0]
    assert _speed(ax, t_end) < 0.3
    # and it does not re-enter on the moving mean while accelerating (at constant speed
    # afterwards an IMU cannot tell motion from rest: the navigator runs the detector
    # only while its own speed is below zupt_max_speed)
    assert not flags[(t > t_end) & (t < t_start + 5.0)].any()


def test_without_the_drift_test_the_pull_away_is_taken_for_rest():
    """The same run with the drift test disabled: the detector stays at rest well past
    0.3 m/s (what the drift test is there for; the test above can fail)."""
    t_start = 20.0
    ax = _pull_away(t_start)
    d = detector()
    d.follow_noise(*measured_std(vibrating(3000, seed=1)))
    d.drift_accel = d.drift_gyro = math.inf
    samples = vibrating(3000, seed=4, accel_x=ax)
    flags = np.array([d.update(s) for s in samples])
    t = np.array([s.t for s in samples])
    gone = t[(t >= t_start) & ~flags]
    t_end = gone[0] if len(gone) else t[-1]
    assert _speed(ax, t_end) > 0.6


def test_a_new_rest_after_a_speed_hint_takes_a_new_reference():
    """Stopped on another slope (the mean specific force differs): a GNSS speed hint
    at rest re-arms the detector."""
    d = detector()
    d.follow_noise(*measured_std(vibrating(3000, seed=1)))
    for s in vibrating(300, seed=5):
        d.update(s)
    assert d.stationary
    tilt = [ImuSample(s.t, s.gyro, s.accel + np.array([0.5, 0.0, 0.0])) for s in vibrating(300, t0=3.0, seed=6)]
    flags = [d.update(s) for s in tilt]
    assert not flags[-1]                       # the mean moved: not at rest on the old reference
    d.speed_hint(6.0, 0.0)
    flags = [d.update(s) for s in
             [ImuSample(s.t, s.gyro, s.accel + np.array([0.5, 0.0, 0.0])) for s in vibrating(200, t0=6.0, seed=7)]]
    assert flags[-1]


def test_navigator_levels_a_vibrating_imu_at_rest_before_the_ins_runs():
    """An idling, tilted IMU standing still with RTK fixes at rest: the noise measured
    while GNSS says the vehicle stands raises the ALIGNER's detector thresholds too,
    so the levelling comes from the stand (eq. 3-4, the tilt to within its standard
    error) and not later, in motion, from the GNSS filter's acceleration. Before, only
    the INS's detector followed the noise, and it exists only once the INS runs."""
    from canav.nav import attitude
    from canav.nav.config import NavConfig
    from canav.nav.navigator import Navigator
    from canav.samples import FixMethod, GnssFix
    roll, pitch = math.radians(1.5), math.radians(-2.0)
    c_nb = attitude.euler_to_dcm(roll, pitch, 0.0)
    nav = Navigator(NavConfig())
    lat, lon = math.radians(52.0), math.radians(5.0)
    imu = vibrating(4000, seed=7)                      # 40 s
    k_fix = 0
    for s in imu:
        if s.t >= 0.1 * k_fix:
            nav.feed(GnssFix(t=s.t, lat=lat, lon=lon, height=50.0, method=FixMethod.RTK_FIXED, hdop=0.8))
            k_fix += 1
        # the level vibrating sample, tilted: f^b = C_n^b (f^n + vibration)
        nav.feed(ImuSample(s.t, c_nb.T @ s.gyro, c_nb.T @ s.accel))
    al = nav.aligner
    assert al.levelled and al.level_source == "stationary"
    assert abs(al.roll - roll) < max(3.0 * al.roll_std, math.radians(0.05))
    assert abs(al.pitch - pitch) < max(3.0 * al.pitch_std, math.radians(0.05))
