"""Line geometry against analytic cases (points built with pymap3d)."""

import math

import numpy as np
import pytest

from canav.guidance.lines import (ABLine, APlusLine, CurveLine, LineError, PivotLine, Swaths,
                                  SwathTracker)
from guidance_geo import bearing_point, enu_point

D = math.radians


def locate(tracker, p, heading_deg):
    return tracker.locate(p[0], p[1], D(heading_deg))


@pytest.mark.parametrize("lat0,lon0,brg", [(52.0, 5.0, 30.0), (-33.9, 18.4, 250.0),
                                           (-45.0, 179.9995, 90.0), (0.0, -179.9999, 0.0),
                                           (70.0, 179.9990, 120.0)])
def test_ab_line_xte_along_and_end(lat0, lon0, brg):
    a = enu_point(lat0, lon0, 0, 0)
    b = bearing_point(lat0, lon0, brg, 200.0)
    tr = SwathTracker(ABLine(a, b, extend=False), Swaths(width=12.0))
    p = bearing_point(lat0, lon0, brg, 80.0, right=1.7)
    t = locate(tr, p, brg + 3.0)
    assert t.xte == pytest.approx(1.7, abs=1e-3)
    assert t.heading_error == pytest.approx(D(3.0), abs=1e-4)
    assert t.along_track == pytest.approx(80.0, abs=1e-3)
    assert t.distance_to_end == pytest.approx(120.0, abs=1e-3)
    assert not t.reverse and t.swath == 0
    # the same point driving against the line's direction
    tr2 = SwathTracker(ABLine(a, b, extend=False), Swaths(width=12.0))
    t = locate(tr2, p, brg + 180.0 - 2.0)
    assert t.reverse
    assert t.xte == pytest.approx(-1.7, abs=1e-3)
    assert t.heading_error == pytest.approx(D(-2.0), abs=1e-4)
    assert t.distance_to_end == pytest.approx(80.0, abs=1e-3)   # A is ahead now
    assert t.along_track == pytest.approx(80.0, abs=1e-3)


def test_sign_convention_positive_right_of_line_in_travel_direction():
    a = enu_point(48.0, 11.0, 0, 0)
    b = enu_point(48.0, 11.0, 0, 100)            # line due north
    east_of_line = enu_point(48.0, 11.0, 0.5, 50)
    t = SwathTracker(ABLine(a, b)).locate(*east_of_line[:2], D(0.0))
    assert t.xte > 0          # driving north, east is right
    t = SwathTracker(ABLine(a, b)).locate(*east_of_line[:2], D(180.0))
    assert t.xte < 0          # driving south, east is left
    # heading error: pointing right of the line is positive
    t = SwathTracker(ABLine(a, b)).locate(*east_of_line[:2], D(5.0))
    assert t.heading_error > 0


def test_past_the_ends_of_a_bounded_line():
    a = enu_point(10.0, 20.0, 0, 0)
    b = enu_point(10.0, 20.0, 100, 0)            # due east, 100 m
    tr = SwathTracker(ABLine(a, b, extend=False))
    t = locate(tr, enu_point(10.0, 20.0, 130, -1.0), 90.0)
    assert t.distance_to_end == pytest.approx(-30.0, abs=1e-3)
    assert t.xte == pytest.approx(1.0, abs=1e-3)   # still perpendicular to the line
    t = SwathTracker(ABLine(a, b, extend=False)).locate(*enu_point(10.0, 20.0, -20, 0)[:2], D(270.0))
    assert t.distance_to_end == pytest.approx(-20.0, abs=1e-3)


def test_aplus_is_unbounded():
    a = enu_point(-20.0, 140.0, 0, 0)
    tr = SwathTracker(APlusLine(a, D(45.0)))
    p = bearing_point(-20.0, 140.0, 45.0, -500.0, right=-2.0)
    t = locate(tr, p, 45.0)
    assert t.xte == pytest.approx(-2.0, abs=1e-3)
    assert t.along_track == pytest.approx(-500.0, abs=1e-3)
    assert math.isinf(t.distance_to_end)


def test_swath_switching_with_hysteresis_both_ways():
    a = enu_point(50.0, 8.0, 0, 0)
    b = enu_point(50.0, 8.0, 0, 100)             # north; right = east
    tr = SwathTracker(ABLine(a, b), Swaths(width=6.0, hysteresis=0.6))
    seq = [(0.0, 0, 0.0), (3.3, 0, 3.3), (3.55, 0, 3.55), (3.7, 1, -2.3), (2.7, 1, -3.3),
           (2.5, 1, -3.5), (2.3, 0, 2.3), (-3.5, 0, -3.5), (-3.7, -1, 2.3), (-2.5, -1, 3.5),
           (-2.3, 0, -2.3)]
    for east, swath, xte in seq:
        t = locate(tr, enu_point(50.0, 8.0, east, 10.0), 0.0)
        assert (t.swath, round(t.xte, 3)) == (swath, pytest.approx(xte, abs=1e-3)), east


def test_swath_overlap_offset_shift_and_pick():
    a = enu_point(50.0, 8.0, 0, 0)
    b = enu_point(50.0, 8.0, 0, 100)
    tr = SwathTracker(ABLine(a, b), Swaths(width=6.0, overlap=0.5, offset=1.0))
    t = locate(tr, enu_point(50.0, 8.0, 12.1, 10.0), 0.0)   # swath 2 at 2*5.5 + 1 = 12
    assert t.swath == 2 and t.xte == pytest.approx(0.1, abs=1e-3)
    tr.shift = 0.3
    t = locate(tr, enu_point(50.0, 8.0, 12.1, 10.0), 0.0)
    assert t.xte == pytest.approx(-0.2, abs=1e-3)
    tr.pick(-1)                                      # swath -1 at -5.5 + 1 + 0.3
    t = locate(tr, enu_point(50.0, 8.0, 12.1, 10.0), 0.0)
    assert t.swath == -1 and t.xte == pytest.approx(12.1 + 4.2, abs=1e-3)
    tr.pick(None)
    t = locate(tr, enu_point(50.0, 8.0, 12.1, 10.0), 0.0)
    assert t.swath == 2


def test_driving_against_the_line_on_a_swath():
    a = enu_point(50.0, 8.0, 0, 0)
    b = enu_point(50.0, 8.0, 0, 100)
    tr = SwathTracker(ABLine(a, b), Swaths(width=6.0))
    t = locate(tr, enu_point(50.0, 8.0, 6.4, 50.0), 180.0)   # heading south on swath 1
    assert t.swath == 1 and t.reverse
    assert t.xte == pytest.approx(-0.4, abs=1e-3)   # east of swath 1 = left when heading south
    assert math.degrees(t.line_heading) == pytest.approx(180.0, abs=1e-3)


@pytest.mark.parametrize("lat0,lon0", [(45.0, 7.0), (-37.0, 179.9998)])
def test_pivot_circle(lat0, lon0):
    c = enu_point(lat0, lon0, 0, 0)
    line = PivotLine(c, 100.0, clockwise=True)
    tr = SwathTracker(line, Swaths(width=6.0))
    p = bearing_point(lat0, lon0, 45.0, 103.0)
    t = locate(tr, p, 135.0)                          # clockwise tangent at bearing 45
    assert t.xte == pytest.approx(-3.0, abs=1e-3)     # outside a right-hand circle: left
    assert t.heading_error == pytest.approx(0.0, abs=1e-4)
    assert t.along_track == pytest.approx(100.0 * D(45.0), abs=1e-3)
    assert t.curvature == pytest.approx(1 / 100.0, rel=1e-9)
    # counter-clockwise travel: the sign flips
    t2 = SwathTracker(line, Swaths(width=6.0)).locate(p[0], p[1], D(315.0))
    assert t2.reverse and t2.xte == pytest.approx(3.0, abs=1e-3)
    assert t2.curvature == pytest.approx(-1 / 100.0, rel=1e-9)
    # the inner swath: radius 94 m
    t3 = SwathTracker(line, Swaths(width=6.0)).locate(*bearing_point(lat0, lon0, 200.0, 94.2)[:2], D(290.0))
    assert t3.swath == 1 and t3.xte == pytest.approx(-0.2, abs=1e-3)   # outside: left
    assert t3.curvature == pytest.approx(1 / 94.0, rel=1e-9)


def test_polyline_corners_interpolated_not_nearest_vertex():
    lat0, lon0 = 40.0, -3.0
    pts = [enu_point(lat0, lon0, 0, n) for n in range(0, 101, 10)]      # north, vertices every 10 m
    pts += [enu_point(lat0, lon0, e, 100) for e in range(10, 101, 10)]  # then east
    line = CurveLine(pts)
    tr = SwathTracker(line, Swaths(width=30.0))
    # between vertices: perpendicular distance (nearest vertex would give sqrt(5^2 + 1))
    t = locate(tr, enu_point(lat0, lon0, 1.0, 45.0), 0.0)
    assert t.xte == pytest.approx(1.0, abs=1e-3)
    assert t.along_track == pytest.approx(45.0, abs=1e-3)
    assert t.heading_error == pytest.approx(0.0, abs=1e-6)
    # outside the corner (north-west of it): distance to the corner, left side
    t = locate(tr, enu_point(lat0, lon0, -3.0, 103.0), 45.0)
    assert t.xte == pytest.approx(-3.0 * math.sqrt(2), abs=1e-3)
    # inside the corner: distance to the nearer leg, right side
    t = locate(tr, enu_point(lat0, lon0, 2.0, 95.0), 0.0)
    assert t.xte == pytest.approx(2.0, abs=1e-3)
    t = locate(tr, enu_point(lat0, lon0, 6.0, 97.0), 90.0)
    assert t.xte == pytest.approx(3.0, abs=1e-3)
    # on the second leg, and the length and distance to the end
    t = locate(tr, enu_point(lat0, lon0, 60.0, 99.5), 90.0)
    assert t.xte == pytest.approx(0.5, abs=1e-3)
    assert t.along_track == pytest.approx(160.0, abs=1e-3)
    assert t.distance_to_end == pytest.approx(40.0, abs=1e-3)
    # beyond the end the last segment continues as a ray
    t = locate(tr, enu_point(lat0, lon0, 130.0, 101.0), 90.0)
    assert t.xte == pytest.approx(-1.0, abs=1e-3)
    assert t.distance_to_end == pytest.approx(-30.0, abs=1e-3)


def test_curve_on_a_circle_matches_the_circle():
    """A densely sampled arc: xte and curvature of swaths match the circle's."""
    lat0, lon0, r = -12.0, 179.9999, 80.0
    pts = [bearing_point(lat0, lon0, a, r) for a in np.arange(0.0, 180.1, 2.0)]
    line = CurveLine(pts)        # clockwise arc from north through east to south
    tr = SwathTracker(line, Swaths(width=10.0))
    chord_sag = r * (1 - math.cos(D(1.0)))   # deepest gap between chord and arc
    for brg, rad in [(33.0, 80.4), (91.0, 69.7), (150.0, 91.0)]:
        t = locate(tr, bearing_point(lat0, lon0, brg, rad), brg + 90.0)
        k = round((r - rad) / 10.0)
        assert t.swath == k
        assert t.xte == pytest.approx(-(rad - (r - 10.0 * k)), abs=chord_sag + 1e-3)
        assert t.heading_error == pytest.approx(0.0, abs=D(1.0))
        assert t.curvature == pytest.approx(1 / (r - 10.0 * k), rel=0.05)


def test_recorded_curve_is_smoothed():
    rng = np.random.default_rng(1)
    lat0, lon0, r = 30.0, 100.0, 60.0
    pts = [bearing_point(lat0, lon0, a, r + rng.normal(0, 0.02)) for a in np.arange(0, 90.01, 0.5)]
    line = CurveLine.from_recording(pts, spacing=1.0, window=5.0)
    tr = SwathTracker(line, Swaths(width=10.0))
    errs = [locate(tr, bearing_point(lat0, lon0, a, r), a + 90.0).xte for a in np.arange(10, 80, 3.7)]
    assert np.max(np.abs(errs)) < 0.02


def test_bad_lines_raise():
    a = enu_point(10.0, 10.0, 0, 0)
    with pytest.raises(LineError):
        ABLine(a, enu_point(10.0, 10.0, 0.1, 0))
    with pytest.raises(LineError):
        CurveLine([a])
    with pytest.raises(LineError):
        PivotLine(a, -5.0)
    with pytest.raises(LineError):
        Swaths(width=6.0, overlap=7.0)
    tr = SwathTracker(PivotLine(a, 20.0), Swaths(width=6.0))
    with pytest.raises(LineError):
        tr.pick(4)        # radius 20 - 24 < 0


def test_heading_to_plane_removes_meridian_convergence():
    a = enu_point(60.0, 25.0, 0, 0)
    line = APlusLine(a, 0.0)
    far = enu_point(60.0, 25.0, 2000.0, 0.0)
    # a true heading of north 2 km east of the origin at 60 N
    h = line.heading_to_plane(far[0], far[1], 0.0)
    gamma = (far[1] - a[1]) * math.sin(far[0])      # convergence of the meridians
    assert math.remainder(h + gamma, 2 * math.pi) == pytest.approx(0.0, abs=2e-6)


def test_heights_do_not_scale_horizontal_distances():
    """A line without heights (0 m) and a vehicle 800 m up: only lat/lon count."""
    a = enu_point(-30.0, 30.0, 0, 0)
    b = enu_point(-30.0, 30.0, 0, 2000)
    line = ABLine((a[0], a[1], 0.0), (b[0], b[1], 0.0))
    p = enu_point(-30.0, 30.0, 1.0, 1500.0)
    p_hi = line.to_plane(p[0], p[1], 800.0)
    p_lo = line.to_plane(p[0], p[1])
    np.testing.assert_allclose(p_hi, p_lo, atol=1e-9)
    assert line.reference(p_hi).s == pytest.approx(1500.0, abs=1e-3)
