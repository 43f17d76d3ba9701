"""canav.eval.latency_bound against hand-computed Fisher information (known
analytic cases of the linear model)."""

import math

import numpy as np
import pytest

from canav.eval.latency_bound import (
    ideal_covariances,
    latency_sigma,
    within_probability,
)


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


def test_position_before_the_turn_carries_the_unknown_latency():
    # error-free INS, no GM, the offset unknown, constant velocity v north for n fixes:
    # z_i = p - v tau + e_i with tau ~ N(0, s0^2) and nothing else to learn it from, so the
    # position's posterior variance is sigma^2 / n + v^2 s0^2 north and sigma^2 / n east
    t, v = _fixes()
    s, s0, n = 0.01, 0.1, len(t) // 2
    _, pos = ideal_covariances(t, v, s, 0.0, 60.0, 0.0, s0, p0=1e4, u0=1e-9)
    assert pos[n - 1, 0, 0] == pytest.approx(s**2 / n + v[0, 0] ** 2 * s0**2, rel=1e-3)
    assert pos[n - 1, 1, 1] == pytest.approx(s**2 / n, rel=1e-3)
    # after the turn the velocity spread tells tau: the north variance drops by orders of magnitude
    assert pos[-1, 0, 0] < 0.01 * pos[n - 1, 0, 0]


def test_within_probability_of_known_distributions():
    r = 0.05
    # isotropic: |e|^2 / sigma^2 ~ chi2(2), P = 1 - exp(-r^2 / 2 sigma^2)
    for sig in (0.01, 0.03, 0.1):
        p = within_probability(np.array([np.eye(2) * sig**2]), r)[0]
        assert p == pytest.approx(1.0 - math.exp(-r * r / (2 * sig * sig)), rel=1e-9)
    # one axis only: P = erf(r / (sigma sqrt 2))
    sig = 0.04
    p = within_probability(np.array([np.diag([sig**2, 1e-16])]), r)[0]
    assert p == pytest.approx(math.erf(r / (sig * math.sqrt(2.0))), abs=2e-3)
    # a rotated anisotropic covariance against a Monte Carlo count
    rng = np.random.default_rng(5)
    c, s = math.cos(0.7), math.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    cov = R @ np.diag([0.05**2, 0.015**2]) @ R.T
    e = rng.multivariate_normal(np.zeros(2), cov, size=200_000)
    mc = np.mean(np.hypot(e[:, 0], e[:, 1]) <= r)
    assert within_probability(cov[None], r)[0] == pytest.approx(mc, abs=4e-3)


@pytest.mark.parametrize("argv", [["--seeds", "x"], ["--within", "-1"], ["--prior", "nan"]])
def test_a_bad_argument_gets_one_line(argv, capsys):
    from canav.eval.latency_bound import main
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and argv[0] in err and "Traceback" not in err
