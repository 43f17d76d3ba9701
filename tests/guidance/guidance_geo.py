"""Helpers of the guidance tests: independent geodesy with pymap3d (not
canav.nav.earth) and hand-made navigation solutions."""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from canav.nav.solution import NavSolution, NavState


def enu_point(lat0_deg: float, lon0_deg: float, east: float, north: float, up: float = 0.0):
    """Geodetic (lat, lon, h) [rad, rad, m] of an ENU offset from an origin."""
    lat, lon, h = pymap3d.enu2geodetic(east, north, up, lat0_deg, lon0_deg, 0.0, deg=True)
    lon = (lon + 180.0) % 360.0 - 180.0
    return math.radians(lat), math.radians(lon), h


def bearing_point(lat0_deg, lon0_deg, bearing_deg, dist, right=0.0):
    """A point `dist` along a bearing from the origin and `right` metres to
    its right (flat ENU offsets, exact on the tangent plane)."""
    b = math.radians(bearing_deg)
    north = dist * math.cos(b) - right * math.sin(b)
    east = dist * math.sin(b) + right * math.cos(b)
    return enu_point(lat0_deg, lon0_deg, east, north)


NAV_LAT0, NAV_LON0 = -35.0, 149.0
D = math.radians


def nav_at(east, north, yaw_deg=0.0, speed=3.0, t=0.0, **kw):
    """A healthy navigation solution at an ENU offset from (NAV_LAT0, NAV_LON0),
    level, heading yaw_deg, moving at `speed`; keyword arguments override fields."""
    lat, lon, h = enu_point(NAV_LAT0, NAV_LON0, east, north)
    yaw = D(yaw_deg)
    sol = NavSolution(t=t, state=kw.pop("state", NavState.NAVIGATING), lat=lat, lon=lon, height=h,
                      vel_ned=np.array([speed * math.cos(yaw), speed * math.sin(yaw), 0.0]),
                      roll=0.0, pitch=0.0, yaw=yaw % (2 * math.pi),
                      pos_cov_ned=np.diag([0.01, 0.01, 0.02]) ** 2,
                      att_cov=np.diag([D(0.1), D(0.1), D(0.3)]) ** 2,
                      euler_std=np.array([D(0.1), D(0.1), D(0.3)]), gnss_age=0.1)
    for k, v in kw.items():
        setattr(sol, k, v)
    return sol
