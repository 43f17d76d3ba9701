"""StateHistory: interpolation inside the buffer and the closed-loop corrections
made after a state was stored. Checked against analytic motion: constant
velocity and a constant rate about a fixed axis."""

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


def test_outside_the_buffer_is_none():
    h = filled([0.0, 0.01, 0.02, 0.03])
    assert h.at(0.035) is None
    assert h.at(-0.001) is None


def test_past_state_carries_later_corrections():
    h = filled([0.0, 0.01, 0.02])
    before = h.at(0.015)
    d = (1e-8, -2e-8, 0.05, 0.1, -0.2, 0.01)
    h.correct(d, (1.0, 0.0, 0.0, 0.0))
    after = h.at(0.015)
    assert np.allclose(np.subtract(after[:6], before[:6]), d, rtol=0, atol=1e-12)
