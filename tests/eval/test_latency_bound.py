"""canav.eval.latency_bound against hand-computed Fisher information (known
analytic cases of the linear model)."""

import math

import numpy as np
import pytest

from canav.eval.latency_bound import latency_sigma


def _fixes(n=200, speed=3.0, rate=10.0):
    t = np.arange(n) / rate
    v = np.zeros((n, 2))
    v[: n // 2, 0] = speed           # north, then back south (a 180 deg turn between)
    v[n // 2:, 0] = -speed
    return t, v


def test_unknown_offset_leaves_the_velocity_spread_as_the_information():
    # error-free INS (q = 0, velocity error 0), no GM, the position offset unknown:
    # z = p - v tau + e, so the information on tau is sum (v_i - mean v)^2 / sigma^2
    t, v = _fixes()
    s, s0 = 0.01, 0.1
    sig = latency_sigma(t, v, s, 0.0, 60.0, 0.0, s0, p0=1e4, u0=1e-9)
    info = np.sum((v[:, 0] - v[:, 0].mean()) ** 2) / s**2 + 1.0 / s0**2
    assert sig[-1] == pytest.approx(1.0 / math.sqrt(info), rel=1e-4)
    # before the turn every fix has the same velocity: the offset hides tau entirely
    assert sig[len(t) // 2 - 1] == pytest.approx(s0, rel=1e-3)


def test_known_offset_leaves_every_fix_informative():
    # the position offset known (p0 -> 0): the information is sum v_i^2 / sigma^2
    t, v = _fixes()
    s, s0 = 0.01, 0.1
    sig = latency_sigma(t, v, s, 0.0, 60.0, 0.0, s0, p0=1e-9, u0=1e-9)
    info = np.sum(v[:, 0] ** 2) / s**2 + 1.0 / s0**2
    assert sig[-1] == pytest.approx(1.0 / math.sqrt(info), rel=1e-4)


def test_more_noise_never_lowers_the_bound():
    t, v = _fixes()
    base = latency_sigma(t, v, 0.005, 0.01, 60.0, 0.005, 0.1)[-1]
    assert latency_sigma(t, v, 0.005, 0.01, 60.0, 0.02, 0.1)[-1] > base
    assert latency_sigma(t, v, 0.005, 0.02, 60.0, 0.005, 0.1)[-1] > base
    assert latency_sigma(t, v, 0.01, 0.01, 60.0, 0.005, 0.1)[-1] > base
