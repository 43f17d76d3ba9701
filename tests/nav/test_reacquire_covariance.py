"""How a consistent run of rejected fixes opens the navigation covariance
(canav.nav.gating.reacquire_covariance, heading_gap): known analytic cases.
A velocity error along the track (the speed wrong, as a GNSS gap of a vibrating
IMU leaves it) must not be read as a heading error; a heading error, which the
non-holonomic constraint turns the INS velocity with, must."""

import math

import numpy as np

from canav.nav.gating import heading_gap, reacquire_covariance
from canav.nav.innovation_monitor import Verdict
from canav.nav.state import D, ins_layout

DEG = math.pi / 180.0


def _along(deg, speed):
    return np.array([speed * math.cos(deg * DEG), speed * math.sin(deg * DEG), 0.0])


def test_a_wrong_speed_is_no_heading_error():
    v_ins = _along(30.0, -1.5)                 # the INS thinks it rolls back at 1.5 m/s ...
    v_true = _along(30.0, 13.5)                # ... heading 30 deg, driving at 13.5 m/s
    assert heading_gap(v_ins, v_ins - v_true, 30.0 * DEG) < 1e-9


def test_a_heading_error_is_the_angle_to_the_course_the_fixes_show():
    v_ins = _along(38.0, 10.0)                 # INS yaw 38 deg, its velocity turned with it (NHC)
    v_true = _along(30.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_ins - v_true, 38.0 * DEG), 8.0 * DEG, rel_tol=1e-9)
    # the same driving backwards (course 180 deg from the yaw) and across north (wrap)
    v_ins, v_true = _along(38.0 + 180.0, 10.0), _along(30.0 + 180.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_ins - v_true, 38.0 * DEG), 8.0 * DEG, rel_tol=1e-9)
    v_ins, v_true = _along(-4.0, 10.0), _along(4.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_ins - v_true, -4.0 * DEG), 8.0 * DEG, rel_tol=1e-9)


def test_no_course_below_the_minimum_speed():
    v_ins = _along(0.0, 0.3)
    assert heading_gap(v_ins, _along(-90.0, 0.1), 1.0) == 0.0


def test_the_covariance_opens_by_offset_drift_and_heading_gap():
    L = ins_layout()
    P = np.eye(L.n) * 1e-4
    v_ins = _along(38.0, 10.0)
    drift = v_ins - _along(30.0, 10.0) + np.array([0.0, 0.0, 0.2])   # innovations INS - fix
    offset = np.array([3.0, -4.0, 0.5])
    verdict = Verdict(True, math.nan, math.inf, 3, 3, offset, drift, math.nan, 1e-6)
    P1 = P.copy()
    reacquire_covariance(P1, L, verdict, 0.02, 0.03, v_ins, 38.0 * DEG, 0.1, 0.5 * DEG)
    dP = np.diag(P1 - P)
    for i, s in enumerate((0.02, 0.02, 0.03)):
        assert math.isclose(dP[L.comp("pos", i)], offset[i] ** 2 + s ** 2, rel_tol=1e-12)
    # the velocity on every axis by the drift's magnitude: the filter's own couplings
    # (the vertical NHC through the pitch) move a speed error to any axis
    for i in range(3):
        assert math.isclose(dP[L.comp("vel", i)], float(drift @ drift) + 0.1 ** 2, rel_tol=1e-12)
    assert math.isclose(dP[L.comp("att", D)], (8.0 * DEG) ** 2 + (0.5 * DEG) ** 2, rel_tol=1e-9)
    off_diag = (P1 - P) - np.diag(dP)
    assert not np.any(off_diag)


def test_the_drift_of_real_position_innovations_gives_the_fixes_course():
    """The sign convention end to end: innovations from measurements.gnss_position
    (INS minus fix) of an INS that moves at v_ins while the antenna moves at v_true,
    fitted by the InnovationMonitor, give heading_gap the true course."""
    from canav.nav import earth
    from canav.nav.innovation_monitor import InnovationMonitor
    from canav.nav.measurements import gnss_position
    L = ins_layout()
    lat0, lon0, h0 = math.radians(52.0), math.radians(10.0), 80.0
    v_ins, v_true = _along(38.0, 10.0), _along(30.0, 10.0)     # the INS turned by 8 deg with its yaw
    mon, v = InnovationMonitor(), None
    for k in range(3):
        t = 0.25 * k
        ins = earth.offset_geodetic(lat0, lon0, h0, v_ins * t)
        fix = earth.offset_geodetic(lat0, lon0, h0, v_true * t + np.array([40.0, 20.0, 0.0]))
        z, _, R = gnss_position(L, *ins, np.eye(3), np.zeros(3), *fix, 0.02, 0.03)
        v = mon.rejected(t, z, R)
    assert v is not None and v.consistent
    assert math.isclose(heading_gap(v_ins, v.rate, 38.0 * DEG), 8.0 * DEG, abs_tol=0.01 * DEG)


def test_the_drift_is_a_measurement_of_the_velocity_error():
    """measurements.velocity_from_drift: z the drift (the INS velocity's error, INS minus
    fix), H the identity on the velocity block, R the slope's noise plus the floor plus
    10 % of the drift; with horizontal innovations only, horizontal rows only."""
    from canav.nav.measurements import velocity_from_drift
    L = ins_layout()
    drift = np.array([6.0, -8.0, 0.5])
    z, H, R = velocity_from_drift(L, drift, np.array([0.05, 0.05, 0.08]), 0.1)
    np.testing.assert_array_equal(z, drift)
    x = np.zeros(L.n)
    x[L.vel] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(H @ x, [1.0, 2.0, 3.0])
    x[L.vel] = 0.0
    x[L.pos] = 1.0
    assert not np.any(H @ x)
    speed2 = float(drift @ drift)
    np.testing.assert_allclose(R, np.array([0.05, 0.05, 0.08]) ** 2 + 0.1 ** 2 + 0.01 * speed2, rtol=1e-12)
    z2, H2, R2 = velocity_from_drift(L, drift[:2], None, 0.1)
    assert z2.shape == (2,) and H2.shape == (2, L.n) and R2.shape == (2,)
