"""The ideal smoother's cross-track bound (canav.post.xte_bound) against analytic cases
and an independent discretisation."""

import math

import numpy as np
import pytest

from canav.eval.outage_bound import van_loan
from canav.post.xte_bound import LateralModel, _continuous, discretise, lateral_variance, smoothed_covariance

SW = 0.008      # white fix noise per axis [m]


def _model(**kw):
    base = dict(gyro_arw=math.radians(0.015), gyro_markov_sigma=math.radians(0.03), gyro_markov_tau=300.0,
                gnss_white=SW, gnss_corr_std=0.008, gnss_corr_tau=30.0, pos0_std=1e3)
    base.update(kw)
    return LateralModel(**base)


@pytest.mark.parametrize("vel", [(3.0, 0.0), (-1.2, 2.5)])
def test_discretisation_matches_the_matrix_exponential(vel):
    m = _model()
    Phi, Qd = discretise(m, vel[0], vel[1], 0.1)
    Phi_vl, Qd_vl = van_loan(*_continuous(m, vel[0], vel[1]), 0.1)
    assert np.allclose(Phi, Phi_vl, rtol=0.0, atol=1e-10)        # expm (Pade) itself: ~1e-12
    assert np.allclose(Qd, Qd_vl, rtol=1e-9, atol=1e-22)


def test_perfect_ins_and_white_fixes_give_sigma_over_root_n():
    """No INS error at all: every fix measures the same constant offset, so at
    every epoch the posterior variance is sigma_w^2 / N."""
    N = 400
    m = _model(gyro_arw=0.0, gyro_markov_sigma=0.0, gnss_corr_std=0.0, psi0_std=0.0)
    vel = np.tile([2.0, 1.0], (N, 1))
    ps = smoothed_covariance(m, 0.1, vel, np.ones(N, bool))
    assert np.allclose(ps[:, 0, 0], SW ** 2 / N, rtol=1e-6)
    assert np.allclose(ps[:, 1, 1], SW ** 2 / N, rtol=1e-6)


def test_perfect_ins_and_gauss_markov_fixes_equal_generalised_least_squares():
    """A constant offset seen through white plus first-order Gauss-Markov noise:
    the posterior variance is (1' S^-1 1)^-1 with S the noise's covariance matrix
    (a dense computation, independent of the Riccati recursion)."""
    N, dt, sc, tau = 300, 0.1, 0.008, 30.0
    m = _model(gyro_arw=0.0, gyro_markov_sigma=0.0, psi0_std=0.0, gnss_corr_std=sc, gnss_corr_tau=tau)
    fix = np.ones(N, bool)
    fix[100:140] = False                                    # a gap changes nothing for a constant
    ps = smoothed_covariance(m, dt, np.tile([3.0, 0.0], (N, 1)), fix)
    k = np.nonzero(fix)[0]
    S = sc ** 2 * np.exp(-np.abs(k[:, None] - k[None, :]) * dt / tau) + SW ** 2 * np.eye(len(k))
    gls = 1.0 / float(np.ones(len(k)) @ np.linalg.solve(S, np.ones(len(k))))
    assert ps[N // 2, 0, 0] == pytest.approx(gls, rel=1e-6)
    assert ps[0, 1, 1] == pytest.approx(gls, rel=1e-6)


def test_the_bound_lies_between_the_white_only_and_the_fix_error():
    """On a long straight the correlated part cannot be averaged away: the bound
    is above the white-noise case and below a single fix's error."""
    N = 3000
    vel = np.tile([3.0, 0.0], (N, 1))
    fix = np.ones(N, bool)
    mid = N // 2
    gm = smoothed_covariance(_model(), 0.1, vel, fix)[mid, 1, 1]
    white = smoothed_covariance(_model(gnss_corr_std=0.0), 0.1, vel, fix)[mid, 1, 1]
    assert white < gm < 0.008 ** 2 + SW ** 2
    # a worse gyro can only make it worse
    worse = smoothed_covariance(_model(gyro_arw=math.radians(0.05)), 0.1, vel, fix)[mid, 1, 1]
    assert worse > gm


def test_lateral_variance_is_the_quadratic_form_of_the_control_point_error():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((6, 6))
    P = A @ A.T
    d = np.array([[1.5, -0.5]])
    n = (-math.sin(0.3), math.cos(0.3))
    a = np.array([n[0], n[1], -n[0] * d[0, 1] + n[1] * d[0, 0], 0, 0, 0])
    assert lateral_variance(P[None], d, n)[0] == pytest.approx(a @ P @ a)
