"""WGS-84 Earth model (canav/nav/earth.py) against pymap3d (used only here),
numeric curvature and published WGS-84 gravity values."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from canav.nav import earth

lat_s = st.floats(-math.radians(89.99), math.radians(89.99))
lon_s = st.floats(-math.pi, math.pi)
h_s = st.floats(-500.0, 50_000.0)
SETTINGS = settings(max_examples=200, deadline=None)
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")


def p3_ecef(lat, lon, h):
    return np.array(pymap3d.geodetic2ecef(lat, lon, h, ell=WGS84, deg=False))


def test_constants_match_pymap3d_ellipsoid():
    assert earth.A == WGS84.semimajor_axis
    assert earth.F == pytest.approx(WGS84.flattening, rel=1e-15)
    assert earth.B == pytest.approx(WGS84.semiminor_axis, abs=1e-6)


# ------------------------------------------------------------- conversions
@given(lat_s, lon_s, h_s)
@SETTINGS
def test_geodetic_to_ecef_matches_pymap3d(lat, lon, h):
    assert np.allclose(earth.geodetic_to_ecef(lat, lon, h), p3_ecef(lat, lon, h), atol=1e-6, rtol=0)


@given(lat_s, lon_s, h_s)
@example(math.radians(85.0), 0.3, 100.0)     # the near-pole branch of the height formula
@example(math.radians(-80.0), 2.0, 0.0)
@example(0.0, 0.0, 0.0)
@SETTINGS
def test_ecef_to_geodetic_round_trip_and_pymap3d(lat, lon, h):
    r = p3_ecef(lat, lon, h)
    lat2, lon2, h2 = earth.ecef_to_geodetic(*r)
    lat3, lon3, h3 = pymap3d.ecef2geodetic(*r, ell=WGS84, deg=False)
    rm, rn = earth.radii(lat)
    assert abs(lat2 - lat) * rm < 1e-4              # sub-mm on the ground
    assert abs(lat2 - lat3) * rm < 1e-4
    assert abs(math.remainder(lon2 - lon, 2 * math.pi)) * rn * math.cos(lat) < 1e-4
    assert abs(h2 - h) < 1e-4 and abs(h2 - h3) < 1e-4


def test_ecef_to_geodetic_on_the_pole():
    lat, lon, h = earth.ecef_to_geodetic(0.0, 0.0, earth.B + 12.0)
    assert lat == pytest.approx(math.pi / 2) and h == pytest.approx(12.0, abs=1e-9)
    lat, _, h = earth.ecef_to_geodetic(0.0, 0.0, -earth.B - 3.0)
    assert lat == pytest.approx(-math.pi / 2) and h == pytest.approx(3.0, abs=1e-9)


@given(lat_s, lon_s, st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).map(np.array))
@SETTINGS
def test_ecef_to_ned_dcm_matches_pymap3d(lat, lon, v):
    c = earth.ecef_to_ned_dcm(lat, lon)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-14) and np.linalg.det(c) == pytest.approx(1.0)
    ref = np.array(pymap3d.ecef2nedv(*v, lat, lon, deg=False))
    assert np.allclose(c @ v, ref, atol=1e-12)


@given(lat_s, lon_s, st.floats(-100, 3000),
       st.tuples(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-300, 300)).map(np.array))
@SETTINGS
def test_local_frame_matches_pymap3d(lat0, lon0, h0, ned):
    fr = earth.LocalFrame(lat0, lon0, h0)
    lat, lon, h = pymap3d.ned2geodetic(*ned, lat0, lon0, h0, ell=WGS84, deg=False)
    assert np.allclose(fr.to_ned(lat, lon, h), ned, atol=1e-6)
    assert np.allclose(pymap3d.geodetic2ned(*fr.to_geodetic(ned), lat0, lon0, h0, ell=WGS84, deg=False),
                       ned, atol=1e-6)


@given(lat_s.filter(lambda x: abs(x) < math.radians(85)), lon_s, st.floats(-100, 3000),
       st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-5, 5)).map(np.array))
@SETTINGS
def test_first_order_offsets_against_pymap3d(lat0, lon0, h0, d):
    """offset_geodetic / geodetic_difference_ned: first order in d/R, i.e.
    |error| <~ |d|^2 / R (< 0.1 mm at 20 m) against the exact tangent plane
    plus the curvature drop of the plane below the ellipsoid."""
    lat, lon, h = earth.offset_geodetic(lat0, lon0, h0, d)
    exact = np.array(pymap3d.geodetic2ned(lat, lon, h, lat0, lon0, h0, ell=WGS84, deg=False))
    rm, rn = earth.radii(lat0)
    dh = math.hypot(d[0], d[1])
    # second-order terms: meridian convergence (d_N d_E tan L / R) and the
    # height change of the scale (d_D d_H / R)
    tol = 3.0 * (dh * dh * (1.0 + abs(math.tan(lat0))) + abs(d[2]) * dh) / rm + 1e-7
    assert abs(exact[0] - d[0]) < tol and abs(exact[1] - d[1]) < tol
    # the tangent plane leaves the curved surface by d^2 / (2 R)
    curv = d[0] ** 2 / (2 * (rm + h0)) + d[1] ** 2 / (2 * (rn + h0))
    assert abs(exact[2] - (d[2] + curv)) < tol
    back = earth.geodetic_difference_ned(lat, lon, h, lat0, lon0, h0)
    assert np.allclose(back, d, atol=1e-8)   # float resolution of lat, lon: ~3e-9 m


def test_geodetic_difference_wraps_longitude():
    d = earth.geodetic_difference_ned(0.1, -math.pi + 1e-7, 0.0, 0.1, math.pi - 1e-7, 0.0)
    _, rn = earth.radii(0.1)
    assert d[1] == pytest.approx(2e-7 * rn * math.cos(0.1), rel=1e-6)


# ------------------------------------------------------------------- radii
@pytest.mark.parametrize("lat_deg", [0.0, 15.0, 33.9, 45.0, 60.0, 80.0, -52.0])
def test_radii_against_numeric_curvature(lat_deg):
    """R_m = d(meridian arc)/dL and R_n = (distance from the axis)/cos L, with
    the arc measured on pymap3d's ellipsoid."""
    lat = math.radians(lat_deg)
    rm, rn = earth.radii(lat)
    dl = 1e-5
    arc = np.linalg.norm(p3_ecef(lat + dl, 0.7, 0.0) - p3_ecef(lat - dl, 0.7, 0.0))
    assert arc / (2 * dl) == pytest.approx(rm, rel=1e-9)
    r = p3_ecef(lat, 0.7, 0.0)
    assert math.hypot(r[0], r[1]) / math.cos(lat) == pytest.approx(rn, rel=1e-12)
    # prime-vertical curvature: the normal section east-west. Its radius is
    # where the ellipsoid normal meets the polar axis: |r - (0, 0, z_axis)|
    z_axis = r[2] - rn * math.sin(lat)
    assert np.linalg.norm(r - np.array([0, 0, z_axis])) == pytest.approx(rn, rel=1e-12)


def test_radii_published_values():
    # WGS-84: R_m(equator) = a (1 - e^2), R_n(equator) = a, R_m(pole) = R_n(pole) = a^2 / b
    rm, rn = earth.radii(0.0)
    assert rm == pytest.approx(6335439.327, abs=1e-3) and rn == 6378137.0
    rm, rn = earth.radii(math.pi / 2)
    assert rm == pytest.approx(6399593.626, abs=1e-3) and rn == pytest.approx(6399593.626, abs=1e-3)


# ----------------------------------------------------------------- gravity
def test_gravity_published_wgs84_values():
    # NIMA TR8350.2 Table 3.4: normal gravity on the ellipsoid
    assert earth.gravity(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-9)
    assert earth.gravity(math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-9)
    assert earth.gravity(-math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-9)
    assert earth.gravity(math.radians(45.0), 0.0) == pytest.approx(9.806199, abs=2e-6)


@pytest.mark.parametrize("lat_deg", [0.0, 20.0, 45.0, 70.0, 90.0])
def test_gravity_somigliana_closed_form(lat_deg):
    """The other closed form of Somigliana: (a g_e cos^2 + b g_p sin^2) / sqrt(a^2 cos^2 + b^2 sin^2)."""
    lat = math.radians(lat_deg)
    ge, gp = 9.7803253359, 9.8321849378
    c2, s2 = math.cos(lat) ** 2, math.sin(lat) ** 2
    g = (earth.A * ge * c2 + earth.B * gp * s2) / math.sqrt(earth.A**2 * c2 + earth.B**2 * s2)
    assert earth.gravity(lat, 0.0) == pytest.approx(g, abs=1e-9)


def test_gravity_free_air_gradient():
    # the normal free-air gradient is -0.3086 mGal/m (3.086e-6 1/s^2) on average
    for lat in (0.0, math.radians(45.0), math.radians(80.0)):
        grad = (earth.gravity(lat, 100.0) - earth.gravity(lat, -100.0)) / 200.0
        assert grad == pytest.approx(-3.086e-6, rel=3e-3)
    # 1 km up: ~3.1 mGal per 10 m, i.e. ~3.08e-3 m/s^2 less
    assert earth.gravity(0.7, 0.0) - earth.gravity(0.7, 1000.0) == pytest.approx(3.086e-3, rel=3e-3)


# ---------------------------------------------------- Earth, transport rate
@given(lat_s, lon_s)
@SETTINGS
def test_earth_rate_is_ecef_z_axis_in_ned(lat, lon):
    ref = np.array(pymap3d.ecef2nedv(0.0, 0.0, earth.OMEGA_IE, lat, lon, deg=False))
    assert np.allclose(earth.earth_rate_ned(lat), ref, atol=1e-18)


@pytest.mark.parametrize("lat_deg,v", [(30.0, (3.0, 0.0, 0.0)), (-45.0, (0.0, 4.0, 0.0)),
                                       (60.0, (2.0, -3.0, 0.5)), (0.0, (-1.0, 1.0, 0.0))])
def test_transport_rate_is_rotation_of_the_ned_frame(lat_deg, v):
    """[w_en^n x] = C_e^n dC_n^e/dt, with C_n^e from pymap3d's ecef2nedv along
    the path of a point moving at v (NED)."""
    lat, lon, h = math.radians(lat_deg), 0.4, 200.0
    v = np.array(v, dtype=float)
    rm, rn = earth.radii(lat)

    dt = 1e-2
    c_en0 = np.array([pymap3d.ecef2nedv(*e, lat, lon, deg=False) for e in np.eye(3)]).T   # C_e^n
    c_en_p = np.array([pymap3d.ecef2nedv(*e, lat + v[0] * dt / (rm + h),
                                         lon + v[1] * dt / ((rn + h) * math.cos(lat)), deg=False)
                       for e in np.eye(3)]).T
    c_en_m = np.array([pymap3d.ecef2nedv(*e, lat - v[0] * dt / (rm + h),
                                         lon - v[1] * dt / ((rn + h) * math.cos(lat)), deg=False)
                       for e in np.eye(3)]).T
    dc_ne = (c_en_p.T - c_en_m.T) / (2 * dt)          # d C_n^e / dt
    omega = c_en0 @ dc_ne                              # skew(w_en^n)
    w = np.array([omega[2, 1], omega[0, 2], omega[1, 0]])
    assert np.allclose(omega, -omega.T, atol=1e-12)
    assert np.allclose(earth.transport_rate_ned(lat, h, v), w, atol=1e-12)
