"""canav.nav.adaptive_noise.CoastNoiseScaler: covariance matching over the gaps' ends."""

import math

import numpy as np
import pytest

from canav.nav.adaptive_noise import CoastNoiseScaler


def test_one_gap_end_sets_the_ratio_and_a_right_scale_stays():
    c = CoastNoiseScaler(forget=0.7, max_scale=100.0)
    assert c.scale == 1.0
    c.gap_end(z_h2=40.0 + 0.02, hph_h=4.0, r_h=0.02)       # the error's power 10 x the predicted
    assert c.scale == pytest.approx(10.0)
    # the next gap coasted with it: P grew 10 x; an error of that power keeps the scale
    c.gap_end(z_h2=40.0 + 0.02, hph_h=40.0, r_h=0.02)
    assert c.scale == pytest.approx(10.0)
    # by hand: num = 0.7 * 40 + 40, den = 0.7 * 4 + 40 / 10
    c.gap_end(z_h2=4.0 + 0.02, hph_h=40.0, r_h=0.02)
    num = 0.7 * (0.7 * 40.0 + 40.0) + 4.0
    den = 0.7 * (0.7 * 4.0 + 4.0) + 4.0
    assert c.scale == pytest.approx(num / den)


def test_floor_ceiling_and_bad_input():
    c = CoastNoiseScaler(max_scale=50.0)
    c.gap_end(0.5, 10.0, 0.02)                  # smaller than predicted: the floor 1
    assert c.scale == 1.0
    c.gap_end(1e6, 1.0, 0.02)
    assert c.scale == 50.0
    for bad in ((math.nan, 1.0, 0.0), (1.0, math.inf, 0.0), (1.0, 0.0, 0.0), (1.0, -1.0, 0.0)):
        c.gap_end(*bad)
        assert c.scale == 50.0


@pytest.mark.parametrize("k", [1.0, 6.0, 30.0])
def test_the_scale_converges_to_the_power_the_gap_ends_show(k):
    # each gap end: a 2-D Gaussian error of per-axis variance k * q (q the unscaled
    # growth per axis) plus the fix noise; P as the filter predicts it with the scale in use
    rng = np.random.default_rng(3)
    c = CoastNoiseScaler(forget=0.98, max_scale=1000.0)
    r = 0.0004
    scales = []
    for _ in range(600):
        q = rng.uniform(2.0, 30.0)                      # gaps of different lengths
        e = rng.normal(0.0, math.sqrt(k * q), 2) + rng.normal(0.0, math.sqrt(r / 2), 2)
        c.gap_end(float(e @ e), 2.0 * q * c.scale, r)
        scales.append(c.scale)
    assert np.mean(scales[300:]) == pytest.approx(k, rel=0.15)


@pytest.mark.parametrize("key,value", [("coast_adapt_max_scale", 0.5), ("coast_adapt_after", 0.0),
                                       ("coast_adapt_learn", -1.0), ("coast_adapt_learn", 1.0)])
def test_bad_coasting_settings_are_refused_by_name(key, value):
    from canav.nav.config import NavConfig
    with pytest.raises(ValueError, match=key):
        NavConfig(**{key: value})
