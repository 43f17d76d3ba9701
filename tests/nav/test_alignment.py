"""Initial alignment (eq. 2-6): levelling, gyro bias, heading from velocity,
stationary detection, moving and short starts. Every input is generated
analytically from C_b^n and gravity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canav.nav import attitude
from canav.nav.alignment import (
    AlignmentConfig,
    Aligner,
    heading_from_velocity,
    level_from_specific_force,
    level_from_specific_force_moving,
    level_std,
)
from canav.nav.earth import OMEGA_IE
from canav.nav.stationary import StationaryDetector
from canav.nav.solution import NavState
from canav.samples import ImuFlag, ImuSample

G = 9.7965  # an arbitrary local gravity, not the detector's default


def f_at_rest(roll, pitch, yaw, g=G):
    """f^b = C_n^b (0, 0, -g): the specific force of a body at rest in NED."""
    return attitude.euler_to_dcm(roll, pitch, yaw).T @ np.array([0.0, 0.0, -g])


def still_samples(roll, pitch, yaw, bias, n, dt=0.1, t0=0.0, sa=0.02, sg=0.002, seed=0, g=G):
    rng = np.random.default_rng(seed)
    f = f_at_rest(roll, pitch, yaw, g)
    return [ImuSample(t=t0 + k * dt, gyro=bias + rng.normal(0.0, sg, 3), accel=f + rng.normal(0.0, sa, 3))
            for k in range(n)]


def cfg_for(g=G, **kw):
    c = AlignmentConfig(**kw)
    c.gravity = g
    return c


# ----------------------------------------------------------------- levelling
@pytest.mark.parametrize("roll_deg,pitch_deg", [
    (0, 0), (3, -2), (-10, 15), (45, 0), (0, -60), (120, 30), (-170, -20), (179, 5), (30, 85)])
@pytest.mark.parametrize("yaw_deg", [0, 137, 271])
def test_level_at_known_tilts(roll_deg, pitch_deg, yaw_deg):
    r, p, y = map(math.radians, (roll_deg, pitch_deg, yaw_deg))
    roll, pitch = level_from_specific_force(f_at_rest(r, p, y))
    assert roll == pytest.approx(attitude.wrap_pi(r), abs=1e-12) or abs(abs(roll) - math.pi) < 1e-12
    assert abs(attitude.wrap_pi(roll - r)) < 1e-12
    assert pitch == pytest.approx(p, abs=1e-12)


@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0, 2 * math.pi), st.floats(9.0, 10.5))
@settings(max_examples=200, deadline=None)
def test_level_property_independent_of_yaw_and_gravity(r, p, y, g):
    roll, pitch = level_from_specific_force(f_at_rest(r, p, y, g))
    assert abs(attitude.wrap_pi(roll - r)) < 1e-10
    assert abs(pitch - p) < 1e-10


def test_level_matches_paper_eq3_eq4_for_moderate_tilt():
    r, p = math.radians(7.0), math.radians(-4.0)
    f = f_at_rest(r, p, 0.3)
    g = float(np.linalg.norm(f))
    roll, pitch = level_from_specific_force(f)
    assert pitch == pytest.approx(math.asin(f[0] / g), abs=1e-13)        # eq. 3
    assert roll == pytest.approx(math.atan(f[1] / f[2]), abs=1e-13)      # eq. 4


def test_level_rejects_bad_input():
    with pytest.raises(ValueError):
        level_from_specific_force(np.array([np.nan, 0.0, -9.8]))
    with pytest.raises(ValueError):
        level_from_specific_force(np.zeros(3))


def test_level_std_against_numeric_derivative():
    f = f_at_rest(math.radians(20), math.radians(-35), 0.0)
    s = np.array([0.01, 0.02, 0.03])
    rs, ps = level_std(f, s)
    h = 1e-6
    jr, jp = np.zeros(3), np.zeros(3)
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        r1, p1 = level_from_specific_force(f + d)
        r0, p0 = level_from_specific_force(f - d)
        jr[i], jp[i] = (r1 - r0) / (2 * h), (p1 - p0) / (2 * h)
    assert rs == pytest.approx(math.sqrt(np.sum((jr * s) ** 2)), rel=1e-6)
    assert ps == pytest.approx(math.sqrt(np.sum((jp * s) ** 2)), rel=1e-6)
    # level: sigma_roll = s_y / g, sigma_pitch = s_x / g
    rs0, ps0 = level_std(np.array([0.0, 0.0, -G]), s)
    assert rs0 == pytest.approx(s[1] / G, rel=1e-12)
    assert ps0 == pytest.approx(s[0] / G, rel=1e-12)



def test_aligner_float_level_std_is_level_std_bit_for_bit():
    """The aligner's per-sample form (Python floats) gives level_std's values
    exactly, and at a degenerate input (no horizontal force) falls back to it
    instead of raising."""
    from canav.nav.alignment import _level_std
    rng = np.random.default_rng(7)
    for _ in range(2000):
        f = rng.normal(size=3) * rng.choice([1e-3, 1.0, 10.0, 1e4])
        sd = np.abs(rng.normal(size=3)) * rng.choice([1e-6, 1e-2, 1.0])
        assert _level_std(*(float(x) for x in f), *(float(x) for x in sd)) == level_std(f, sd)
    with np.errstate(all="ignore"):
        ref = level_std(np.zeros(3), np.ones(3))
        got = _level_std(0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    assert np.array_equal(np.array(got), np.array(ref), equal_nan=True)

@given(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8), st.floats(0, 2 * math.pi),
       st.floats(-2, 2), st.floats(-2, 2), st.floats(-1, 1))
@settings(max_examples=200, deadline=None)
def test_level_while_moving_recovers_attitude(r, p, y, an, ae, ad):
    a = np.array([an, ae, ad])
    fb = attitude.euler_to_dcm(r, p, y).T @ (a - np.array([0.0, 0.0, G]))   # f^n = a^n - g^n
    roll, pitch = level_from_specific_force_moving(fb, a, y, G)
    assert abs(attitude.wrap_pi(roll - r)) < 1e-9
    assert abs(pitch - p) < 1e-9


def test_level_while_moving_reduces_to_static():
    f = f_at_rest(0.1, -0.2, 1.0)
    assert np.allclose(level_from_specific_force_moving(f, np.zeros(3), 2.5, G),
                       level_from_specific_force(f), atol=1e-12)


def test_level_while_moving_differs_from_static_when_accelerating():
    # 0.5 m/s^2 forward acceleration read as tilt by eq. 3: ~2.9 deg pitch error
    r, p, y = 0.02, 0.03, 0.0
    a = np.array([0.5, 0.0, 0.0])
    fb = attitude.euler_to_dcm(r, p, y).T @ (a - np.array([0.0, 0.0, G]))
    _, p_static = level_from_specific_force(fb)
    _, p_moving = level_from_specific_force_moving(fb, a, y, G)
    assert abs(p_static - p) > math.radians(2.5)
    assert abs(p_moving - p) < 1e-12


# ------------------------------------------------------------------- heading
@pytest.mark.parametrize("vn,ve,yaw_deg", [
    (1, 0, 0), (1, 1, 45), (0, 1, 90), (-1, 1, 135), (-1, 0, 180), (-1, -1, 225), (0, -1, 270),
    (1, -1, 315), (3, -1e-9, 360 - math.degrees(1e-9 / 3))])
def test_heading_from_velocity_all_quadrants(vn, ve, yaw_deg):
    yaw, _ = heading_from_velocity(vn, ve, 0.01)
    assert 0.0 <= yaw < 2 * math.pi
    assert abs(attitude.wrap_pi(yaw - math.radians(yaw_deg))) < 1e-9


def test_heading_sigma_is_sigma_v_over_speed():
    for speed in (0.2, 1.0, 3.0, 10.0):
        _, s = heading_from_velocity(speed * math.cos(1.0), speed * math.sin(1.0), 0.03)
        assert s == pytest.approx(0.03 / speed, rel=1e-12)
    _, s_low = heading_from_velocity(0.1, 0.0, 0.03)
    _, s_high = heading_from_velocity(3.0, 0.0, 0.03)
    assert s_low > s_high
    assert heading_from_velocity(0.0, 0.0, 0.03) == (0.0, math.inf)
    with pytest.raises(ValueError):
        heading_from_velocity(math.nan, 1.0, 0.1)


def test_heading_sigma_with_covariance_against_monte_carlo():
    rng = np.random.default_rng(3)
    v = np.array([1.5, -2.0])
    cov = np.array([[0.04**2, 0.6 * 0.04 * 0.02], [0.6 * 0.04 * 0.02, 0.02**2]])
    yaw, s = heading_from_velocity(v[0], v[1], cov)
    # isotropic covariance equals the scalar form
    assert heading_from_velocity(v[0], v[1], np.eye(2) * 0.03**2)[1] == pytest.approx(0.03 / np.linalg.norm(v))
    draws = rng.multivariate_normal(v, cov, size=200_000)
    yaws = np.arctan2(draws[:, 1], draws[:, 0])
    err = (yaws - yaw + math.pi) % (2 * math.pi) - math.pi
    assert s == pytest.approx(float(np.std(err)), rel=0.02)


# --------------------------------------------------------- stationary detector
def test_detector_at_rest_and_in_motion():
    cfg = cfg_for()
    det = StationaryDetector(cfg)
    res = [det.update(s) for s in still_samples(0.05, -0.03, 1.0, np.radians([0.3, -0.2, 0.1]), 50)]
    assert not res[0]                 # undecided until the window is full
    assert all(res[12:])
    # a vibrating, accelerating vehicle: specific force varies by ~0.5 m/s^2
    f = f_at_rest(0.05, -0.03, 1.0)
    moving = [det.update(ImuSample(t=5.0 + 0.1 * k, gyro=np.zeros(3),
                                   accel=f + np.array([0.5 * math.sin(2.0 * k), 0.0, 0.0])))
              for k in range(20)]
    assert not any(moving[3:])


def test_detector_rejects_rotation_and_wrong_gravity():
    cfg = cfg_for()
    f = f_at_rest(0.0, 0.0, 0.0)
    det = StationaryDetector(cfg)
    # constant 5 deg/s turn: quiet gyro but the mean rate is not a bias
    r = [det.update(ImuSample(t=0.1 * k, gyro=np.array([0.0, 0.0, math.radians(5.0)]), accel=f)) for k in range(30)]
    assert not any(r)
    det = StationaryDetector(cfg)
    r = [det.update(ImuSample(t=0.1 * k, gyro=np.zeros(3), accel=f * 1.05)) for k in range(30)]
    assert not any(r)


def test_detector_resets_on_bad_sample_gap_and_speed_hint():
    cfg = cfg_for()
    samples = still_samples(0.0, 0.0, 0.0, np.zeros(3), 40)
    det = StationaryDetector(cfg)
    for s in samples[:20]:
        det.update(s)
    assert det.stationary
    bad = ImuSample(t=2.05, gyro=np.array([np.nan, 0, 0]), accel=samples[0].accel, flags=ImuFlag.GYRO_ERROR)
    assert det.update(bad) is False
    assert det.update(samples[21]) is False      # window restarted
    det2 = StationaryDetector(cfg)
    for s in samples[:20]:
        det2.update(s)
    late = ImuSample(t=samples[19].t + 5.0, gyro=samples[20].gyro, accel=samples[20].accel)
    assert det2.update(late) is False            # gap restarts the window
    det3 = StationaryDetector(cfg)
    for s in samples[:20]:
        det3.update(s)
    det3.speed_hint(samples[20].t, 1.5)          # GNSS says moving (creeping at constant speed)
    assert det3.update(samples[20]) is False
    assert det3.update(ImuSample(t=samples[20].t + 2.0, gyro=samples[21].gyro, accel=samples[21].accel)) is False


# -------------------------------------------------------------------- aligner
def test_aligner_levels_and_estimates_gyro_bias():
    r, p, y = math.radians(2.5), math.radians(-1.5), 2.0
    bias = np.radians([0.35, -0.25, 0.15])
    sg, sa = 0.003, 0.03
    n = 600
    al = Aligner(cfg_for(accel_bias_std=0.0, gyro_bias_stability_std=0.0))
    assert al.state == NavState.WAITING
    for s in still_samples(r, p, y, bias, n, sa=sa, sg=sg, seed=7):
        al.add_imu(s)
    assert al.state == NavState.HEADING_PENDING and al.levelled
    m = al.gyro_bias_samples
    assert n - 5 <= m <= n                       # all but the held-back guard samples
    # standard error of the mean (eq. 6), plus the unknown Earth rate in quadrature
    expect_std = math.sqrt(sg**2 / m + OMEGA_IE**2 / 3)
    assert np.allclose(al.gyro_bias_std, expect_std, rtol=0.1)
    assert np.all(np.abs(al.gyro_bias - bias) < 4 * al.gyro_bias_std)
    assert abs(al.roll - r) < 4 * al.roll_std
    assert abs(al.pitch - p) < 4 * al.pitch_std
    assert al.roll_std == pytest.approx(sa / math.sqrt(m) / G, rel=0.15)


def test_aligner_bias_error_statistics_match_reported_sigma():
    """Over independent runs the bias error spread equals the reported sigma."""
    bias = np.radians([0.2, 0.1, -0.3])
    errs, sig = [], []
    for seed in range(40):
        al = Aligner(cfg_for(gyro_bias_stability_std=0.0))
        for s in still_samples(0.0, 0.0, 0.0, bias, 100, sg=0.005, seed=100 + seed):
            al.add_imu(s)
        assert al.gyro_bias_samples > 90
        errs.append(al.gyro_bias - bias)
        sig.append(al.gyro_bias_std)
    errs = np.array(errs).ravel()
    assert float(np.std(errs)) == pytest.approx(float(np.mean(sig)), rel=0.3)


def test_short_stationary_period_gives_larger_sigma():
    bias = np.radians([0.3, 0.3, 0.3])
    short, long_ = Aligner(cfg_for(gyro_bias_stability_std=0.0)), Aligner(cfg_for(gyro_bias_stability_std=0.0))
    for s in still_samples(0.02, 0.01, 0.0, bias, 16, seed=1):   # 1.5 s
        short.add_imu(s)
    for s in still_samples(0.02, 0.01, 0.0, bias, 400, seed=1):  # 40 s
        long_.add_imu(s)
    assert short.levelled and long_.levelled
    assert short.stationary_samples < 20 < long_.stationary_samples
    assert np.all(short.gyro_bias_std > 3 * long_.gyro_bias_std)
    assert short.roll_std > long_.roll_std
    too_short = Aligner(cfg_for())
    for s in still_samples(0.02, 0.01, 0.0, bias, 8, seed=1):    # 0.7 s: below the window
        too_short.add_imu(s)
    assert too_short.state == NavState.LEVELLING and not too_short.levelled
    assert np.all(too_short.gyro_bias_std == pytest.approx(math.radians(0.4)))


def test_motion_onset_does_not_leak_into_levelling():
    r, p, y = 0.03, -0.02, 0.5
    bias = np.radians([0.1, 0.2, -0.1])
    al = Aligner(cfg_for(accel_bias_std=0.0))
    still = still_samples(r, p, y, bias, 100, sa=0.005, sg=0.0005, seed=2)
    for s in still:
        al.add_imu(s)
    # pull away: forward acceleration rising to 1 m/s^2 with engine vibration;
    # the detector needs a sample or two to notice, the guard keeps them out
    cbn = attitude.euler_to_dcm(r, p, y)
    fwd = np.array([math.cos(y), math.sin(y), 0.0])
    for k in range(30):
        tau = 0.1 * (k + 1)
        a = fwd * (1.0 - math.exp(-tau / 0.5)) + np.array([0.0, 0.0, 0.15 * math.sin(9.0 * tau)])
        al.add_imu(ImuSample(t=10.0 + 0.1 * k, gyro=bias, accel=cbn.T @ (a - np.array([0.0, 0.0, G]))))
        al.speed_hint(10.0 + 0.1 * k, 0.5 * tau)
    # exactly the mean of the first m (stationary) samples, none of the motion
    m = al.stationary_samples
    assert 95 <= m <= 100
    roll_m, pitch_m = level_from_specific_force(np.mean([s.accel for s in still[:m]], axis=0))
    assert al.pitch == pytest.approx(pitch_m, abs=1e-12) and al.roll == pytest.approx(roll_m, abs=1e-12)
    assert abs(al.pitch - p) < math.radians(0.01)


def test_constant_acceleration_without_vibration_is_vetoed_by_speed_hint():
    """A smooth constant acceleration on a slope is indistinguishable from rest
    for the IMU alone (|f| ~ g, no variance); a GNSS speed hint vetoes it."""
    r, p, y = 0.0, 0.0, 0.0
    fb = attitude.euler_to_dcm(r, p, y).T @ (np.array([0.3, 0.0, 0.0]) - np.array([0.0, 0.0, G]))
    fooled, guarded = Aligner(cfg_for()), Aligner(cfg_for())
    for k in range(40):
        s = ImuSample(t=0.1 * k, gyro=np.zeros(3), accel=fb)
        fooled.add_imu(s)
        guarded.speed_hint(s.t, 0.3 * s.t)
        guarded.add_imu(s)
    assert fooled.levelled and abs(fooled.pitch - math.atan(0.3 / G)) < 1e-9   # the physics limit
    assert not guarded.levelled


def test_new_stationary_period_relevels_and_bias_pools():
    bias = np.radians([0.3, -0.1, 0.2])
    al = Aligner(cfg_for())
    for s in still_samples(0.05, 0.0, 0.0, bias, 100, seed=4):
        al.add_imu(s)
    n1 = al.gyro_bias_samples
    assert abs(al.roll - 0.05) < 0.002
    # drive (large accelerations), then stop on a different slope
    f = f_at_rest(0.05, 0.0, 0.0)
    for k in range(30):
        al.add_imu(ImuSample(t=10.0 + 0.1 * k, gyro=bias + np.array([0, 0, 0.3]), accel=f + [1.0, 0.5, 0.0]))
    for s in still_samples(-0.04, 0.03, 1.0, bias, 150, t0=13.0, seed=5):
        al.add_imu(s)
    assert abs(al.roll + 0.04) < 0.002 and abs(al.pitch - 0.03) < 0.002
    assert al.gyro_bias_samples > n1 + 130


def test_short_later_stop_keeps_the_long_levelling():
    """A brief false 'rest' during a slow pull-away (or a short stop) must not
    replace 30 s of levelling, unless it lasts relevel_time."""
    bias = np.zeros(3)
    al = Aligner(cfg_for(relevel_time=10.0))
    for s in still_samples(0.05, 0.0, 0.0, bias, 300, seed=4):
        al.add_imu(s)
    roll0, n0 = al.roll, al.stationary_samples
    f = f_at_rest(0.05, 0.0, 0.0)
    for k in range(10):
        al.add_imu(ImuSample(t=30.0 + 0.1 * k, gyro=np.zeros(3), accel=f + [0.6 * (-1) ** k, 0.0, 0.0]))
    for s in still_samples(-0.04, 0.03, 0.0, bias, 40, t0=31.0, seed=5):      # 4 s
        al.add_imu(s)
    assert al.roll == roll0 and al.stationary_samples == n0
    for s in still_samples(-0.04, 0.03, 0.0, bias, 80, t0=35.0, seed=6):      # the same stop goes on: 12 s
        al.add_imu(s)
    assert abs(al.roll + 0.04) < 0.002 and al.stationary_samples < n0


def test_speed_hint_threshold_follows_its_sigma():
    """A GNSS-filter speed of 12 cm/s with a 5 cm/s sigma is noise at rest, not
    motion; without its sigma it vetoes rest (threshold speed_hint_max)."""
    samples = still_samples(0.0, 0.0, 0.0, np.zeros(3), 40)
    noisy, no_sigma, moving = Aligner(cfg_for()), Aligner(cfg_for()), Aligner(cfg_for())
    for s in samples:
        noisy.speed_hint(s.t, 0.12, 0.05)
        no_sigma.speed_hint(s.t, 0.12)
        moving.speed_hint(s.t, 0.2, 0.05)
        for al in (noisy, no_sigma, moving):
            al.add_imu(s)
    assert noisy.levelled and noisy.stationary
    assert not no_sigma.levelled and not moving.levelled and not moving.stationary


def test_moving_start_levels_from_gnss_acceleration():
    """No stationary data: roll and pitch from f^n = a^n - g^n."""
    r, p, y = math.radians(4.0), math.radians(-3.0), math.radians(200.0)
    a = np.array([0.3, -0.2, 0.05])
    fb = attitude.euler_to_dcm(r, p, y).T @ (a - np.array([0.0, 0.0, G]))
    rng = np.random.default_rng(11)
    al = Aligner(cfg_for())
    for k in range(30):
        al.add_imu(ImuSample(t=0.1 * k, gyro=np.radians([0.3, 0.3, 1.0]) + rng.normal(0, 0.003, 3),
                             accel=fb + np.array([0.4 * math.sin(1.7 * k), 0.0, 0.0])))  # moving: not at rest
    assert al.state == NavState.LEVELLING
    ok = al.level_in_motion(al.t, a, y, accel_cov=np.eye(3) * 0.01**2)
    assert ok and al.levelled and al.level_source == "motion"
    assert al.state == NavState.HEADING_PENDING
    # the averaged vibration term is the residual: judge against the reported sigma
    assert abs(al.roll - r) < 3 * al.roll_std
    assert abs(al.pitch - p) < 3 * al.pitch_std
    assert np.all(al.gyro_bias == 0.0)
    assert np.allclose(al.gyro_bias_std, math.radians(0.4))


def test_moving_start_lever_arm_centripetal_correction():
    """Antenna acceleration includes w x (w x l); the aligner removes it."""
    r, p, y = math.radians(2.0), math.radians(1.0), 0.7
    psi_dot = math.radians(20.0)
    cbn = attitude.euler_to_dcm(r, p, y)
    w_b = cbn.T @ np.array([0.0, 0.0, psi_dot])
    lever = np.array([2.0, 0.3, -2.5])
    a_imu = np.array([0.1, 0.4, 0.0])
    a_ant = a_imu + cbn @ np.cross(w_b, np.cross(w_b, lever))
    fb = cbn.T @ (a_imu - np.array([0.0, 0.0, G]))
    cfg = cfg_for(motion_rate_max=math.radians(30.0))
    naive, corrected = Aligner(cfg), Aligner(cfg)
    for al in (naive, corrected):
        for k in range(10):
            al.add_imu(ImuSample(t=0.1 * k, gyro=w_b, accel=fb))
    assert naive.level_in_motion(0.9, a_ant, y)
    assert corrected.level_in_motion(0.9, a_ant, y, imu_to_antenna_b=lever)
    assert math.hypot(naive.roll - r, naive.pitch - p) > math.radians(0.5)
    assert abs(corrected.roll - r) < 1e-6 and abs(corrected.pitch - p) < 1e-6


def test_moving_levelling_refused_when_rotating_or_after_stationary_levelling():
    al = Aligner(cfg_for())
    f = f_at_rest(0.0, 0.0, 0.0)
    for k in range(10):
        al.add_imu(ImuSample(t=0.1 * k, gyro=np.array([0.0, 0.0, math.radians(15.0)]), accel=f))
    assert not al.level_in_motion(0.9, np.zeros(3), 0.0)
    assert not al.level_in_motion(0.9, np.array([np.nan, 0, 0]), 0.0)
    al2 = Aligner(cfg_for())
    for s in still_samples(0.01, 0.02, 0.0, np.zeros(3), 50):
        al2.add_imu(s)
    assert al2.level_source == "stationary"
    assert not al2.level_in_motion(al2.t, np.zeros(3), 0.0)


def test_aligner_heading_needs_speed():
    cfg = cfg_for(min_heading_speed=1.0)
    al = Aligner(cfg)
    for s in still_samples(0.0, 0.0, 0.0, np.zeros(3), 30):
        al.add_imu(s)
    assert al.state == NavState.HEADING_PENDING
    assert not al.set_heading_from_velocity(0.5, 0.5, 0.01)       # 0.7 m/s: too slow
    assert not al.set_heading_from_velocity(1.0, 1.0, 0.2)        # too uncertain (8 deg)
    assert al.set_heading_from_velocity(-2.0, -2.0, 0.02)
    assert al.yaw == pytest.approx(math.radians(225.0))
    assert al.yaw_std == pytest.approx(0.02 / math.sqrt(8.0))
    assert al.aligned and al.state == NavState.NAVIGATING


def test_gyro_bias_sigma_includes_bias_stability():
    bias = np.radians([0.1, 0.1, 0.1])
    stab = math.radians(0.01)
    al = Aligner(cfg_for(gyro_bias_stability_std=stab))
    for s in still_samples(0.0, 0.0, 0.0, bias, 300, sg=0.001, seed=3):
        al.add_imu(s)
    n = al.gyro_bias_samples
    assert np.allclose(al.gyro_bias_std, math.sqrt(0.001**2 / n + stab**2 + OMEGA_IE**2 / 3), rtol=0.02)


def test_remove_earth_rate_after_heading():
    """At rest the gyros measure bias + C_n^b w_ie^n (eq. 6 keeps both); with
    roll, pitch, heading and latitude the Earth rate is taken out."""
    lat = math.radians(-33.9)
    r, p, y = math.radians(2.0), math.radians(-1.0), math.radians(250.0)
    bias = np.radians([0.2, -0.3, 0.1])
    cbn = attitude.euler_to_dcm(r, p, y)
    w_ie_b = cbn.T @ np.array([OMEGA_IE * math.cos(lat), 0.0, -OMEGA_IE * math.sin(lat)])
    al = Aligner(cfg_for(gyro_bias_stability_std=0.0, accel_bias_std=0.0))
    for s in still_samples(r, p, y, bias + w_ie_b, 400, sa=1e-5, sg=1e-7, seed=2):
        al.add_imu(s)
    assert np.allclose(al.gyro_bias, bias + w_ie_b, atol=1e-7)
    assert not al.remove_earth_rate(lat)          # no heading yet
    assert al.set_heading(y, math.radians(0.5))
    sd_before = al.gyro_bias_std.copy()
    assert al.remove_earth_rate(lat)
    assert np.allclose(al.gyro_bias, bias, atol=1e-7)
    assert np.all(al.gyro_bias_std < sd_before)
    assert not al.remove_earth_rate(lat)          # only once
    assert np.allclose(al.gyro_bias, bias, atol=1e-7)


def test_level_in_motion_uses_the_imu_data_up_to_t():
    """A GNSS epoch older than the newest IMU sample (latency) levels from the
    IMU data of its own time."""
    y = 0.3
    a = np.array([0.2, 0.0, 0.0])
    fb1 = attitude.euler_to_dcm(0.05, 0.02, y).T @ (a - np.array([0.0, 0.0, G]))
    fb2 = attitude.euler_to_dcm(-0.04, -0.03, y).T @ (a - np.array([0.0, 0.0, G]))
    al = Aligner(cfg_for())
    for k in range(20):
        al.add_imu(ImuSample(t=0.1 * k, gyro=np.zeros(3), accel=fb1 if k < 10 else fb2))
        al.speed_hint(0.1 * k, 2.0)
    assert al.level_in_motion(0.9, a, y)
    assert abs(al.roll - 0.05) < 1e-9 and abs(al.pitch - 0.02) < 1e-9
    assert al.level_in_motion(1.9, a, y)            # a motion levelling may be renewed
    assert abs(al.roll + 0.04) < 1e-9 and abs(al.pitch + 0.03) < 1e-9
    assert not al.level_in_motion(10.0, a, y)       # no IMU data at that time


def test_level_while_moving_rejects_free_fall_and_nan():
    with pytest.raises(ValueError):
        level_from_specific_force_moving(np.zeros(3), np.array([0.0, 0.0, G]), 0.0, G)
    with pytest.raises(ValueError):
        level_from_specific_force_moving(np.array([0.0, 0.0, -G]), np.zeros(3), math.nan, G)
    al = Aligner(cfg_for())
    for k in range(10):
        al.add_imu(ImuSample(t=0.1 * k, gyro=np.zeros(3), accel=np.zeros(3)))
    assert not al.level_in_motion(0.9, np.array([0.0, 0.0, G]), 0.0)
    assert not al.levelled
