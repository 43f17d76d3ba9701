"""The rejected-innovation test (canav.nav.innovation_monitor): its false-alarm
rate on zero-mean innovations (white Gaussian of any scatter, and the 0.5 m
outliers each in its own direction of a multipath burst) against the alpha it
is built for, and its detection of a consistent offset (constant, and drifting
as a wrong heading makes it) with a fix noise larger than the fix reports.
Monte Carlo with fixed seeds; the bounds are binomial, not tuned."""

import math

import numpy as np
import pytest
from scipy.stats import binom, f as f_dist

from canav.nav.innovation_monitor import (InnovationMonitor, InnovationMonitorConfig, burst_likelier,
                                          consistency_test, direction_p_value, g_limit)


def _windows(rng, trials, n, d, draw):
    t = np.arange(n) * 0.1
    hits = 0
    for _ in range(trials):
        z = draw(rng, n, d)
        hits += consistency_test(t, z, np.full((n, d), 0.01 ** 2), ALPHA).consistent
    return hits


ALPHA = 1e-2      # a large alpha so that the false-alarm rate is measurable in a few thousand trials


@pytest.mark.parametrize("n", [5, 8, 12])
def test_false_alarm_rate_on_one_dimensional_white_innovations_is_alpha(n):
    """Zero-mean white innovations, 30x the fix's noise, all along one direction
    (the case the F(1, n - 2) law is exact for): the count of false alarms is
    Binomial(trials, alpha); inside its 99.9 % two-sided interval."""
    rng = np.random.default_rng(n)
    trials = 4000
    u = np.array([0.6, 0.8])
    hits = _windows(rng, trials, n, 2, lambda g, n, d: 0.3 * np.outer(g.standard_normal(n), u))
    lo, hi = binom.ppf(0.0005, trials, ALPHA), binom.ppf(0.9995, trials, ALPHA)
    assert lo <= hits <= hi, (hits, lo, hi)


@pytest.mark.parametrize("n,d", [(5, 2), (8, 2), (10, 3)])
def test_false_alarm_rate_on_isotropic_white_innovations_is_below_alpha(n, d):
    """Isotropic white innovations: the statistic is F(d, d (n - 2)), the test at
    the F(1, n - 2) quantile is conservative: at most the binomial 99.9 % bound."""
    rng = np.random.default_rng(n * 10 + d)
    trials = 4000
    hits = _windows(rng, trials, n, d, lambda g, n, d: 0.3 * g.standard_normal((n, d)))
    assert hits <= binom.ppf(0.999, trials, ALPHA), hits


def test_false_alarm_rate_on_random_direction_outliers():
    """0.5 m outliers each in its own direction (on a circle, not Gaussian), on
    top of a small filter error: the rate stays at alpha (at most the 99.9 %
    binomial bound)."""
    rng = np.random.default_rng(7)
    trials = 4000

    def circle(g, n, d):
        a = g.uniform(0, 2 * math.pi, n)
        return np.c_[0.5 * np.cos(a), 0.5 * np.sin(a)] + 0.01 * g.standard_normal((n, 2)) + 0.02

    hits = _windows(rng, trials, 10, 2, circle)
    assert hits <= binom.ppf(0.999, trials, ALPHA), hits


def test_limit_is_the_f_quantile():
    assert g_limit(1e-3, 10) == pytest.approx(f_dist.ppf(0.999, 1, 8))
    assert g_limit(1e-3, 3) == math.inf        # too few residual degrees of freedom


@pytest.mark.parametrize("noise_scale", [1.0, 3.0])
def test_consistent_offset_is_detected_within_ten_fixes(noise_scale):
    """A 0.3 m step of every fix, RTK noise 1 cm as reported or 3 cm (the fix
    under-reports its noise): detected at the default alpha within 10 fixes
    (1 s at 10 Hz) in every one of 200 trials."""
    rng = np.random.default_rng(3)
    step = np.array([0.2, -0.22, 0.03])
    worst = 0
    for _ in range(200):
        mon = InnovationMonitor()
        for k in range(1, 11):
            z = step + noise_scale * np.array([0.01, 0.01, 0.02]) * rng.standard_normal(3)
            v = mon.rejected(0.1 * k, z, [0.01 ** 2, 0.01 ** 2, 0.02 ** 2])
            if v is not None and v.consistent:
                worst = max(worst, k)
                np.testing.assert_allclose(v.offset, step, atol=0.05 * noise_scale)
                break
        else:
            pytest.fail("not detected in 10 fixes")
    assert worst <= 10


def test_drifting_offset_gives_its_rate():
    """A wrong heading: the innovations grow linearly (0.4 m/s); the line fit
    takes the drift out of the scatter, the offset is the latest one and the
    rate the drift."""
    rng = np.random.default_rng(5)
    mon = InnovationMonitor()
    rate = np.array([0.1, 0.4])
    v = None
    for k in range(8):
        t = 0.1 * k
        v = mon.rejected(t, np.array([0.15, 0.1]) + rate * t + 0.01 * rng.standard_normal(2), [1e-4, 1e-4])
    assert v is not None and v.consistent
    np.testing.assert_allclose(v.rate, rate, atol=0.05)
    np.testing.assert_allclose(v.offset, np.array([0.15, 0.1]) + rate * 0.7, atol=0.02)
    assert v.scatter < 3.0


def test_three_rejections_of_a_fast_drift_give_its_rate_and_latest_offset():
    """The verdict from 3 rejections (the direction test's minimum) carries the line
    through them: after a GNSS gap the INS velocity can be 10 m/s off, and at 4 Hz
    three rejected fixes 0.25 s apart already show it; the mean of the three would
    lag the latest offset by the drift times 0.25 s and show no drift at all."""
    rng = np.random.default_rng(7)
    mon = InnovationMonitor()
    drift = np.array([9.7, -18.6, 0.3])            # m/s, as road seed 10 after a gap
    off0 = np.array([30.0, -80.0, -5.0])
    v = None
    for k in range(3):
        t = 0.25 * k
        v = mon.rejected(t, off0 + drift * t + 0.02 * rng.standard_normal(3), [4e-4, 4e-4, 1e-3])
    assert v is not None and v.consistent and v.n == 3
    np.testing.assert_allclose(v.rate, drift, atol=0.3)
    np.testing.assert_allclose(v.offset, off0 + drift * 0.5, atol=0.05)
    # the slope's sigma from the fix noise: sigma / sqrt(sum (t - mean t)^2), 0.125 s^2 here
    np.testing.assert_allclose(v.rate_std, np.sqrt([4e-4, 4e-4, 1e-3]) / math.sqrt(0.125), rtol=1e-9)


def test_rate_std_is_the_spread_of_the_fitted_drift():
    """Monte Carlo: the rate of 4 innovations with white noise of the reported R
    scatters by rate_std (2000 windows; chi-square bound on the variance ratio)."""
    rng = np.random.default_rng(11)
    t = np.array([0.0, 0.2, 0.4, 0.6])
    r = np.full((4, 2), 0.02 ** 2)
    rates = []
    for _ in range(2000):
        z = np.array([1.0, -0.5]) + np.outer(t, [0.3, 0.1]) + 0.02 * rng.standard_normal((4, 2))
        v = consistency_test(t, z, r, 1e-4, direction=True)
        rates.append(v.rate)
    ratio = np.var(np.array(rates), axis=0, ddof=1) / v.rate_std ** 2
    assert np.all(np.abs(ratio - 1.0) < 0.1), ratio


def test_random_burst_is_never_taken_for_an_offset():
    """20 rejections of a 2 s multipath burst (0.5 m, each in its own
    direction), tested after every rejection at the default alpha (1e-4): no
    consistent verdict in 500 bursts (union bound 16 tests x 1e-4 per burst)."""
    rng = np.random.default_rng(11)
    false = 0
    for _ in range(500):
        mon = InnovationMonitor()
        for k in range(20):
            a = rng.uniform(0, 2 * math.pi)
            v = mon.rejected(0.1 * k, [0.5 * math.cos(a), 0.5 * math.sin(a)], [1e-4, 1e-4])
            false += bool(v is not None and v.consistent)
    assert false <= 2, false


def test_window_restarts_and_ignores_bad_input():
    mon = InnovationMonitor(InnovationMonitorConfig(min_count=5, direction_test=False))
    for k in range(4):
        assert mon.rejected(0.1 * k, [0.3, 0.0], [1e-4, 1e-4]) is None
    assert mon.rejected(0.5, [math.nan, 0.0], [1e-4, 1e-4]) is None and len(mon) == 4
    assert mon.rejected(0.6, [0.3, 0.0, 0.1], [1e-4] * 3) is None and len(mon) == 1   # another dimension
    mon.accepted()
    assert len(mon) == 0
    # the window drops rejections older than `window` seconds
    for k in range(5):
        mon.rejected((mon.cfg.window + 0.5) * k, [0.3, 0.0], [1e-4, 1e-4])
    assert len(mon) == 1


def test_config_is_validated_with_the_key_named():
    from canav.service.config import ConfigError, config_from_dict
    with pytest.raises(ValueError, match="alpha"):
        InnovationMonitorConfig(alpha=1.5)
    with pytest.raises(ConfigError, match="navigation.innovation_monitor.min_count"):
        config_from_dict({"navigation": {"innovation_monitor": {"min_count": 3}}})
    with pytest.raises(ConfigError, match="navigation.reacquire_floor.heading"):
        config_from_dict({"navigation": {"reacquire_floor": {"heading": -1.0}}})


# ----------------------------------------------------------------------------- direction test
def test_direction_p_value_is_the_arc_law():
    """n directions inside an arc w (w <= pi): n (w / 2 pi)^(n - 1), whatever the
    magnitudes and wherever the arc lies (across +-pi too); beyond pi: 1."""
    ang = np.array([3.1, -3.1, 3.0])                  # across the +-pi cut: arc 0.2 - 2 (pi - 3.1) ...
    z = np.c_[np.cos(ang), np.sin(ang)] * np.array([[0.3], [2.0], [0.05]])
    w = (2 * math.pi - 3.1 - 3.1) + 0.1               # from 3.0 to -3.1 (= 3.183)
    assert direction_p_value(z) == pytest.approx(3 * (w / (2 * math.pi)) ** 2)
    z4 = np.c_[np.cos([0.0, 0.1, 0.05, 0.2]), np.sin([0.0, 0.1, 0.05, 0.2]), np.ones(4)]   # a third column ignored
    assert direction_p_value(z4) == pytest.approx(4 * (0.2 / (2 * math.pi)) ** 3)
    assert direction_p_value(np.c_[np.cos([0.0, 2.0, 4.0]), np.sin([0.0, 2.0, 4.0])]) == 1.0   # arc 4 rad > pi
    assert direction_p_value(np.array([[1.0, 0.0]])) == 1.0


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_direction_false_alarm_rate_on_uniform_directions_is_alpha(n):
    """Independent uniform directions, magnitudes drawn anyhow (0.1-1 m): the
    p-value is uniform, P(p < alpha) = alpha exactly (for alpha small enough
    that the arc is below pi): inside the binomial 99.9 % interval."""
    rng = np.random.default_rng(100 + n)
    trials = 4000
    hits = 0
    for _ in range(trials):
        a = rng.uniform(-math.pi, math.pi, n)
        r = rng.uniform(0.1, 1.0, n)
        hits += direction_p_value(np.c_[r * np.cos(a), r * np.sin(a)]) < ALPHA
    lo, hi = binom.ppf(0.0005, trials, ALPHA), binom.ppf(0.9995, trials, ALPHA)
    assert lo <= hits <= hi, (hits, lo, hi)


def test_step_is_found_after_the_same_number_of_fixes_at_every_rate():
    """A 0.3 m step of every fix (1 cm horizontal noise as reported, 2 cm
    vertical): found by the direction test at the 3rd or 4th rejection in 199
    of 200 trials, whatever the fix rate (the decision counts innovations; the
    same innovations at 1 Hz and at 10 Hz give the same verdicts)."""
    rng = np.random.default_rng(21)
    step = np.array([0.18, 0.24, 0.0])
    at = []
    for _ in range(200):
        zs = [step + np.array([0.01, 0.01, 0.02]) * rng.standard_normal(3) for _ in range(10)]
        ks = []
        for dt in (0.1, 1.0):
            mon = InnovationMonitor()
            k_found = None
            for k, z in enumerate(zs, start=1):
                v = mon.rejected(dt * k, z, [0.01 ** 2, 0.01 ** 2, 0.02 ** 2])
                if v is not None and v.consistent:
                    k_found = k
                    np.testing.assert_allclose(v.offset[:2], step[:2], atol=0.03)
                    break
            ks.append(k_found)
        assert ks[0] == ks[1]
        at.append(ks[0])
    assert all(k is not None for k in at)
    assert sum(k <= 4 for k in at) >= 199, np.bincount(at)


def test_random_burst_at_one_hertz_is_not_taken_either():
    """The 2 s burst of test_random_burst_is_never_taken_for_an_offset at 1 Hz
    and 10 Hz alike: 500 bursts of 20 rejections in their own directions, at
    most 2 consistent verdicts (union bound: 18 direction and 16 F tests of
    1e-4 each per burst)."""
    rng = np.random.default_rng(12)
    for dt in (0.1, 1.0):
        false = 0
        for _ in range(500):
            mon = InnovationMonitor()
            for k in range(20):
                a = rng.uniform(0, 2 * math.pi)
                v = mon.rejected(dt * k, [0.5 * math.cos(a), 0.5 * math.sin(a), 0.02 * rng.standard_normal()],
                                 [1e-4, 1e-4, 4e-4])
                false += bool(v is not None and v.consistent)
        assert false <= 2, (dt, false)


def test_burst_likelier_in_one_dimension_is_the_analytic_threshold():
    # N(0, s) against N(0, s + m): equal likelihoods where z^2 (1/s - 1/(s+m)) = ln((s+m)/s)
    s, m = 0.15 ** 2, 0.35 ** 2
    z_eq = math.sqrt(math.log((s + m) / s) / (1.0 / s - 1.0 / (s + m)))
    assert 0.2 < z_eq < 0.35
    assert not burst_likelier([0.99 * z_eq], [[s]], [[m]])
    assert burst_likelier([1.01 * z_eq], [[s]], [[m]])
    assert burst_likelier([-1.01 * z_eq], [[s]], [[m]])


def test_burst_likelier_never_for_a_zero_innovation_or_without_a_burst():
    S = np.diag([0.03, 0.02, 0.01]) ** 2
    M = np.diag([0.3, 0.3, 0.02]) ** 2
    assert not burst_likelier(np.zeros(3), S, M)
    assert not burst_likelier([1.0, -2.0, 0.5], S, np.zeros((3, 3)))   # no scatter: the same law
    assert not burst_likelier([0.1, 0.0, 0.0], np.zeros((3, 3)), M)    # S not positive definite


def test_burst_likelier_separates_a_ring_of_outliers_from_good_fixes():
    # the window: eight 0.5 m outliers evenly around (second moment 0.125 m^2 on each horizontal
    # axis, none vertical, so the vertical terms cancel); the filter's horizontal sigma 15 cm (grown
    # in the run) or 3 cm (steady). Burst likelier exactly where |z_h|^2 > r^2 =
    # 2 ln((s + m) / s) / (1/s - 1/(s + m)); a good fix (N(0, S)) is beyond with probability
    # exp(-r^2 / 2 s): the Monte Carlo share inside its binomial bounds, the ring beyond r
    rng = np.random.default_rng(7)
    a = np.arange(8) * math.pi / 4.0
    Z = np.column_stack([0.5 * np.cos(a), 0.5 * np.sin(a), np.zeros(8)])
    M = Z.T @ Z / len(Z)
    m = 0.125
    for sig in (0.15, 0.03):
        s = sig * sig
        S = np.diag([s, s, 0.03 ** 2])
        r2 = 2.0 * math.log((s + m) / s) / (1.0 / s - 1.0 / (s + m))
        b = rng.uniform(0.0, 2.0 * math.pi, 200)
        rad = 1.02 * math.sqrt(r2)
        ring = np.column_stack([rad * np.cos(b), rad * np.sin(b), rng.normal(0.0, 0.03, 200)])
        assert all(burst_likelier(z, S, M) for z in ring)
        assert not any(burst_likelier(0.98 * z, S, M) for z in ring)
        n = 4000
        good = rng.multivariate_normal(np.zeros(3), S, n)
        hits = sum(burst_likelier(z, S, M) for z in good)
        p = math.exp(-r2 / (2.0 * s))
        lo, hi = binom.ppf(1e-4, n, p), binom.ppf(1.0 - 1e-4, n, p)
        assert lo <= hits <= hi, (sig, hits, n * p)
    # at 15 cm a 0.42 m outlier (NIS 7.8, inside the run's gate) is taken for the burst; the
    # price: 11 % of good fixes too (each joins the window; the next is taken)
    assert 0.3 < math.sqrt(2.0 * math.log((0.0225 + m) / 0.0225) / (1.0 / 0.0225 - 1.0 / (0.0225 + m))) < 0.42


def test_second_moment_is_the_mean_outer_product_of_the_window():
    mon = InnovationMonitor()
    assert mon.second_moment(2) is None
    zs = [[0.3, 0.0], [0.0, -0.4], [0.1, 0.2]]
    for k, z in enumerate(zs):
        mon.rejected(0.2 * k, z, [1e-4, 1e-4])
    Z = np.array(zs)
    np.testing.assert_allclose(mon.second_moment(2), Z.T @ Z / 3, rtol=1e-12)
    assert mon.second_moment(3) is None                 # another dimension than the window's
    np.testing.assert_allclose(mon.second_moment(2, skip_last=True), Z[:2].T @ Z[:2] / 2, rtol=1e-12)
    mon.accepted()
    mon.rejected(1.0, [0.3, 0.0], [1e-4, 1e-4])
    assert mon.second_moment(2, skip_last=True) is None  # only the fix being judged
