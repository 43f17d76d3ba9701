"""canav.nav.adaptive_noise.fading_factor and coast_fading: the navigation block of P
faded at the fixes that end a coast (the paper's fading factor, eq. 19-21, read in P's
directions)."""

import math

import numpy as np
import pytest

from canav.nav.adaptive_noise import coast_fading, fading_factor


def _spd(n, rng):
    a = rng.standard_normal((n, n))
    return a @ a.T + n * np.eye(n)


def test_fading_scales_the_navigation_block_and_keeps_the_sensor_block():
    rng = np.random.default_rng(1)
    P0 = _spd(6, rng)
    P = P0.copy()
    nav = slice(0, 4)
    assert coast_fading(P, nav, 10.0) == 10.0
    assert np.allclose(P[nav, nav], 10.0 * P0[nav, nav])
    assert np.allclose(P[nav, 4:], math.sqrt(10.0) * P0[nav, 4:])
    assert np.allclose(P[4:, nav], math.sqrt(10.0) * P0[4:, nav])
    assert np.array_equal(P[4:, 4:], P0[4:, 4:])
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0                     # a congruence keeps it positive
    d0, d = np.sqrt(np.diag(P0)), np.sqrt(np.diag(P))             # the correlations are kept
    assert np.allclose(P / np.outer(d, d), P0 / np.outer(d0, d0))
    for lam in (1.0, 0.5, math.nan):
        P = P0.copy()
        assert coast_fading(P, nav, lam) == 1.0
        assert np.array_equal(P, P0)


def test_the_factor_is_the_trace_ratio_where_p_is_isotropic():
    # S0 = s I, R = r I: lambda = (|z|^2 / m - r) / s, the paper's eq. 19-21 trace ratio
    s, r = 4.0, 1e-4
    for z in ([10.0, 0.0], [3.0, -7.0, 1.0], [0.5, 0.5]):
        z = np.array(z)
        m = z.size
        expect = max(1.0, (float(z @ z) / m - r) / s)
        assert fading_factor(z, s * np.eye(m), np.full(m, r), 100.0) == pytest.approx(expect, rel=1e-9)


def test_the_factor_reads_the_innovation_in_p_s_directions():
    # P long along the track (N), short across it (E): the same |z| is typical along the
    # track and far outside P across it, where the trace ratio sees nothing
    S0 = np.diag([1.5, 0.01])
    R = np.full(2, 1e-4)
    along, across = np.array([0.4, 0.0]), np.array([0.0, 0.4])
    assert fading_factor(along, S0, R, 100.0) == 1.0
    lam = fading_factor(across, S0, R, 100.0)
    S = lam * S0 + np.diag(R)
    assert float(across @ np.linalg.solve(S, across)) == pytest.approx(2.0, rel=1e-9)
    assert lam == pytest.approx((0.16 / 2.0 - 1e-4) / 0.01, rel=1e-9)    # 0.16 / (lambda 0.01 + 1e-4) = 2
    assert (0.16 - 2e-4) / 1.51 < 1.0                                     # the trace ratio: no fading
    # a correlated S0 and a ceiling
    rng = np.random.default_rng(7)
    for _ in range(50):
        S0 = _spd(3, rng) * rng.uniform(1e-4, 1.0)
        R = rng.uniform(1e-5, 1e-3, 3)
        z = rng.standard_normal(3) * rng.uniform(0.01, 3.0)
        lam = fading_factor(z, S0, R, 1000.0)
        nis = float(z @ np.linalg.solve(lam * S0 + np.diag(R), z))
        if lam == 1.0:
            assert float(z @ np.linalg.solve(S0 + np.diag(R), z)) <= 3.0 + 1e-9
        elif lam < 1000.0:
            assert nis == pytest.approx(3.0, rel=1e-6)
        else:
            assert nis >= 3.0
    assert fading_factor(np.array([100.0, 0.0]), np.eye(2) * 1e-4, np.full(2, 1e-4), 25.0) == 25.0


def test_bad_input_gives_no_fading():
    S0, R = np.eye(2), np.full(2, 1e-4)
    for z in (np.array([math.nan, 1.0]), np.array([])):
        assert fading_factor(z, S0 if z.size else np.zeros((0, 0)), R[: z.size], 100.0) == 1.0
    assert fading_factor(np.array([5.0, 5.0]), S0, np.zeros(2), 100.0) == 1.0
    assert fading_factor(np.array([5.0, 5.0]), np.full((2, 2), math.inf), R, 100.0) == 1.0


def _with_attitude_sigmas(P, sigmas):
    """P with its first len(sigmas) standard deviations set, its correlations kept."""
    d = np.sqrt(np.diag(P)).copy()
    d[: len(sigmas)] = sigmas
    C = P / np.outer(np.sqrt(np.diag(P)), np.sqrt(np.diag(P)))
    return C * np.outer(d, d)


def test_the_attitude_is_faded_at_most_to_its_linear_limit():
    rng = np.random.default_rng(3)
    nav, att, lim = slice(0, 6), slice(0, 3), math.radians(10.0)
    # one attitude sigma already beyond the limit, one that reaches it, one that stays below
    P0 = _with_attitude_sigmas(_spd(8, rng) * 1e-4, np.radians([25.0, 0.5, 0.01]))
    lam = 1e4                                                      # sqrt: x100
    P = P0.copy()
    assert coast_fading(P, nav, lam, att, lim) == lam
    sd0, sd = np.sqrt(np.diag(P0)), np.sqrt(np.diag(P))
    assert np.allclose(sd[:3], np.radians([25.0, 10.0, 1.0]), rtol=1e-12)
    assert np.allclose(sd[3:6], 100.0 * sd0[3:6])                 # velocity, position by lambda
    assert np.array_equal(P[6:, 6:], P0[6:, 6:])                   # the sensor block kept
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0                       # still a congruence
    assert np.allclose(P / np.outer(sd, sd), P0 / np.outer(sd0, sd0))   # correlations kept
    # where every attitude sigma stays below the limit it is the plain fading
    P0 = _with_attitude_sigmas(_spd(8, rng) * 1e-4, np.radians([2.0, 1.0, 1.0]))
    P, Q = P0.copy(), P0.copy()
    coast_fading(P, nav, 4.0, att, lim)
    coast_fading(Q, nav, 4.0)
    assert np.allclose(P, Q, rtol=1e-12, atol=0.0)
