"""canav.nav.course_turn.CourseTurn against analytic velocity tracks."""

import math

import pytest

from canav.nav.course_turn import CourseTurn


def circle(rate: float, speed: float, t: float, psi0: float = 0.3):
    """(v_north, v_east) of a vehicle turning at `rate` [rad/s] (yaw convention)."""
    psi = psi0 + rate * t
    return speed * math.cos(psi), speed * math.sin(psi)


@pytest.mark.parametrize("rate_deg", [-30.0, -3.0, 0.0, 2.0, 12.0])
@pytest.mark.parametrize("hz", [1.0, 4.0, 10.0])
def test_rate_of_a_constant_turn(rate_deg, hz):
    ct = CourseTurn(window=1.0)
    rate = math.radians(rate_deg)
    dt = 1.0 / hz
    for k in range(40):
        ct.add(k * dt, *circle(rate, 6.0, k * dt))
    t = 39 * dt
    assert ct.rate(t) == pytest.approx(rate, abs=1e-12)
    # between fixes (an NHC update at an IMU time) it reads the last pair
    assert ct.rate(t + 0.5 * dt) == pytest.approx(rate, abs=1e-12)


def test_the_pair_is_at_least_a_window_apart():
    ct = CourseTurn(window=1.0)
    # 10 Hz: a turn for the last 0.5 s only, straight before
    for k in range(30):
        t = 0.1 * k
        psi = 0.0 if t <= 2.5 else math.radians(10.0) * (t - 2.5)
        ct.add(t, 5.0 * math.cos(psi), 5.0 * math.sin(psi))
    # course change from t = 1.9 to 2.9: 4 deg over 1 s
    assert math.degrees(ct.rate(2.9)) == pytest.approx(4.0, abs=1e-9)


def test_reversal_is_not_a_turn():
    ct = CourseTurn(window=1.0)
    ct.add(0.0, 2.0, 0.0)
    ct.add(1.0, -2.0, 0.1)       # driving back along the same line
    assert abs(ct.rate(1.0)) < math.radians(6.0)


def test_no_course_when_slow_in_a_gap_or_without_history():
    ct = CourseTurn(window=1.0, min_speed=1.5)
    assert ct.rate(5.0) is None
    ct.add(0.0, *circle(0.2, 1.4, 0.0))
    ct.add(1.0, *circle(0.2, 1.6, 1.0))
    assert ct.rate(1.0) is None                      # below min_speed at one end
    ct = CourseTurn(window=1.0)
    ct.add(0.0, *circle(0.2, 3.0, 0.0))
    ct.add(1.0, *circle(0.2, 3.0, 1.0))
    assert ct.rate(1.0) == pytest.approx(0.2)
    assert ct.rate(1.9) == pytest.approx(0.2)
    assert ct.rate(2.5) is None                      # no fix for more than a window: a gap
    ct.add(6.0, *circle(0.2, 3.0, 6.0))
    assert ct.rate(6.0) is None                      # its pair is 5 s old
    assert ct.rate(0.5) is None                      # before the second entry


def test_bad_and_old_entries_are_ignored_and_time_shifts():
    ct = CourseTurn(window=1.0, keep=2.0)
    for k in range(50):
        ct.add(0.1 * k, *circle(0.1, 4.0, 0.1 * k))
    ct.add(4.95, math.nan, 1.0)
    ct.add(3.0, 1.0, 1.0)                            # older than the newest
    assert len(ct) <= 31                             # window + keep at 10 Hz
    r = ct.rate(4.9)
    assert r == pytest.approx(0.1)
    ct.shift_time(-100.0)
    assert ct.rate(4.9 - 100.0) == pytest.approx(r)
