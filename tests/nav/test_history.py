"""StateHistory: interpolation inside the buffer, linear extrapolation a little
past its newest state (a fix that arrives before the IMU reaches its time), and
the closed-loop corrections made after a state was stored. Checked against
analytic motion: constant velocity and a constant rate about a fixed axis."""

import math

import numpy as np

from canav.nav.history import StateHistory

V = (1e-7, 2e-7, -0.3, 2.0, 1.5, -0.3)     # d/dt of lat, lon, h, vn, ve, vd
W = 0.4                                    # rad/s about AXIS
AXIS = np.array([0.2, -0.3, 0.9]) / np.linalg.norm([0.2, -0.3, 0.9])
LIN0 = (-0.59, 2.64, 40.0, 3.0, 1.0, 0.0)


def state(t):
    lin = tuple(a + v * t for a, v in zip(LIN0, V))
    q = (math.cos(W * t / 2),) + tuple(math.sin(W * t / 2) * AXIS)
    return lin + q


def filled(times):
    h = StateHistory(1.5)
    for t in times:
        h.append(t, state(t))
    return h


def test_interpolation_is_exact_for_linear_motion():
    h = filled([0.0, 0.01, 0.02, 0.03])
    s = h.at(0.017)
    assert np.allclose(s[:6], state(0.017)[:6], rtol=0, atol=1e-12)
    assert np.allclose(s[6:], state(0.017)[6:], atol=1e-6)


def test_extrapolation_within_ahead_follows_velocity_and_rate():
    h = filled([0.0, 0.01, 0.02, 0.03])
    t = 0.0375
    s = h.at(t, ahead=0.01)
    assert s is not None
    assert np.allclose(s[:6], state(t)[:6], rtol=0, atol=1e-12)
    # a linear quaternion step of a constant rate: error of order (W dt)^3, here 1e-8 rad
    dq = np.asarray(s[6:]) - np.asarray(state(t)[6:])
    assert np.linalg.norm(dq) < 1e-6
    assert abs(np.linalg.norm(s[6:]) - 1.0) < 1e-12


def test_no_extrapolation_beyond_ahead_or_without_it():
    h = filled([0.0, 0.01, 0.02, 0.03])
    assert h.at(0.035) is None                  # ahead defaults to 0: outside the buffer
    assert h.at(0.0401, ahead=0.01) is None
    assert h.at(-0.001, ahead=0.01) is None     # before the buffer: never extrapolated
    one = filled([0.0])
    assert one.at(0.005, ahead=0.01) is None    # one state gives no velocity


def test_extrapolated_state_carries_later_corrections():
    h = filled([0.0, 0.01, 0.02])
    before = h.at(0.025, ahead=0.01)
    d = (1e-8, -2e-8, 0.05, 0.1, -0.2, 0.01)
    h.correct(d, (1.0, 0.0, 0.0, 0.0))
    after = h.at(0.025, ahead=0.01)
    assert np.allclose(np.subtract(after[:6], before[:6]), d, rtol=0, atol=1e-12)
