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
    assert heading_gap(v_ins, v_true - v_ins, 30.0 * DEG) < 1e-9


def test_a_heading_error_is_the_angle_to_the_course_the_fixes_show():
    v_ins = _along(38.0, 10.0)                 # INS yaw 38 deg, its velocity turned with it (NHC)
    v_true = _along(30.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_true - v_ins, 38.0 * DEG), 8.0 * DEG, rel_tol=1e-9)
    # the same driving backwards (course 180 deg from the yaw) and across north (wrap)
    v_ins, v_true = _along(38.0 + 180.0, 10.0), _along(30.0 + 180.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_true - v_ins, 38.0 * DEG), 8.0 * DEG, rel_tol=1e-9)
    v_ins, v_true = _along(-4.0, 10.0), _along(4.0, 10.0)
    assert math.isclose(heading_gap(v_ins, v_true - v_ins, -4.0 * DEG), 8.0 * DEG, rel_tol=1e-9)


def test_no_course_below_the_minimum_speed():
    v_ins = _along(0.0, 0.3)
    assert heading_gap(v_ins, _along(90.0, 0.1), 1.0) == 0.0


def test_the_covariance_opens_by_offset_drift_and_heading_gap():
    L = ins_layout()
    P = np.eye(L.n) * 1e-4
    v_ins = _along(38.0, 10.0)
    drift = _along(30.0, 10.0) - v_ins + np.array([0.0, 0.0, 0.2])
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
