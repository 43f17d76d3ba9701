"""Guidance line geometry on a local tangent plane.

Every line keeps its vertices in a `canav.nav.earth.LocalFrame` at the line's
origin (its first point), so lines anywhere on Earth work the same, including
the southern hemisphere and lines crossing longitude 180 (the frame is exact
through ECEF; no longitude arithmetic). Coordinates on the plane are
(north, east) [m]; headings are clockwise from north [rad].

Each line answers `reference(p)` for a plane point p: the signed lateral
offset `y` of p from the *reference line* (positive right of the line looking
along the line's own direction), the arc length `s` of the foot point, the
line's heading and curvature (positive = turning right) at the foot point.
Parallel swaths are the curves at constant lateral offset from the
reference line (`SwathTracker`), so for every line type the distance to swath
k is y - y_k, interpolated along the geometry (never nearest-vertex).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from canav.nav.attitude import wrap_2pi, wrap_pi
from canav.nav.earth import LocalFrame, ecef_to_ned_dcm


class LineError(ValueError):
    """A guidance line that cannot be built (too few points, zero length, ...)."""


@dataclass(slots=True)
class RefPoint:
    """Where a plane point lies relative to the reference line."""

    y: float           # signed lateral offset [m], + right of the line direction
    s: float           # arc length of the foot point from the line's start [m]
    heading: float     # line heading at the foot point [rad], line direction
    curvature: float   # line curvature at the foot point [1/m], + turning right


class GuidanceLine(ABC):
    """Base class: a line with a local plane at its origin."""

    kind = "line"

    def __init__(self, origin: tuple[float, float, float], name: str = "", extend: bool = True):
        lat0, lon0, h0 = (float(v) for v in origin)
        if not (math.isfinite(lat0) and math.isfinite(lon0) and math.isfinite(h0)):
            raise LineError("line origin is not finite")
        if abs(lat0) > math.pi / 2:
            raise LineError(f"origin latitude {math.degrees(lat0):.3f} deg out of range")
        self.origin = (lat0, lon0, h0)
        self.frame = LocalFrame(lat0, lon0, h0)
        self._c_en0 = ecef_to_ned_dcm(lat0, lon0)
        self.name = name
        self.extend = extend  # False: the line ends at its last point (END_OF_LINE)

    # --- plane conversions -------------------------------------------------
    def to_plane(self, lat: float, lon: float, h: float | None = None) -> np.ndarray:
        """(north, east) [m] of the horizontal position (lat, lon) on the line's
        local plane. The height `h` is not used: every point is taken at the
        line's height, so that a line without heights (GeoJSON, KML: 0 m) and
        a vehicle at its true height (hundreds of metres) compare horizontally
        (projecting each at its own height would scale distances by h/R,
        8 cm per km at 500 m)."""
        ned = self.frame.to_ned(lat, lon, self.origin[2])
        return ned[:2].copy()

    def to_geodetic(self, p) -> tuple[float, float, float]:
        """Geodetic point on the plane at (north, east); returns (lat, lon, h)."""
        return self.frame.to_geodetic([float(p[0]), float(p[1]), 0.0])

    def heading_to_plane(self, lat: float, lon: float, yaw: float) -> float:
        """A true heading at (lat, lon) expressed in the line's plane (removes
        the meridian convergence between the point and the origin)."""
        d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        v = self._c_en0 @ (ecef_to_ned_dcm(lat, lon).T @ d)
        return wrap_2pi(math.atan2(v[1], v[0]))

    def plane_rotation(self, lat: float, lon: float) -> np.ndarray:
        """2x2 rotation taking local NE vectors at (lat, lon) into the plane."""
        c = self._c_en0 @ ecef_to_ned_dcm(lat, lon).T
        return c[:2, :2]

    # --- geometry ----------------------------------------------------------
    @property
    @abstractmethod
    def length(self) -> float:
        """Arc length of the reference line [m] (inf for unbounded lines)."""

    @property
    def closed(self) -> bool:
        return False

    @abstractmethod
    def reference(self, p: np.ndarray) -> RefPoint:
        """Foot point of plane point p on the reference line."""

    def lateral_limits(self) -> tuple[float, float]:
        """Allowed range of swath offsets (pivot: radius must stay > 0)."""
        return (-math.inf, math.inf)

    def describe(self) -> dict:
        return {"type": self.kind, "name": self.name}


class ABLine(GuidanceLine):
    """Straight line through A and B (geodetic, rad). The line's direction is
    A -> B; it extends beyond both ends unless extend=False."""

    kind = "ab"

    def __init__(self, a: tuple[float, float, float], b: tuple[float, float, float],
                 name: str = "", extend: bool = True):
        a = tuple(float(v) for v in a) if len(a) == 3 else (float(a[0]), float(a[1]), 0.0)
        super().__init__(a, name, extend)
        b = tuple(float(v) for v in b) if len(b) == 3 else (float(b[0]), float(b[1]), a[2])
        self.a = a
        self.b = b
        pb = self.to_plane(b[0], b[1])
        self._len = float(math.hypot(pb[0], pb[1]))
        if self._len < 0.5:
            raise LineError(f"A and B are only {self._len:.3f} m apart (need >= 0.5 m)")
        self.heading = wrap_2pi(math.atan2(pb[1], pb[0]))
        self._u = pb / self._len

    @property
    def length(self) -> float:
        return self._len

    def reference(self, p: np.ndarray) -> RefPoint:
        u = self._u
        s = float(p[0] * u[0] + p[1] * u[1])
        y = float(-p[0] * u[1] + p[1] * u[0])  # right-hand normal (-u_e, u_n)
        return RefPoint(y, s, self.heading, 0.0)

    def describe(self) -> dict:
        return {"type": self.kind, "name": self.name,
                "a_deg": [math.degrees(self.a[0]), math.degrees(self.a[1])],
                "b_deg": [math.degrees(self.b[0]), math.degrees(self.b[1])],
                "heading_deg": math.degrees(self.heading)}


class APlusLine(ABLine):
    """Straight line through a point with a true heading (rad); unbounded."""

    kind = "aplus"

    def __init__(self, a: tuple[float, float, float], heading: float, name: str = ""):
        a = tuple(float(v) for v in a) if len(a) == 3 else (float(a[0]), float(a[1]), 0.0)
        if not math.isfinite(heading):
            raise LineError("A+ heading is not finite")
        GuidanceLine.__init__(self, a, name, True)
        self.a = a
        self.heading = wrap_2pi(heading)
        self._u = np.array([math.cos(self.heading), math.sin(self.heading)])
        self._len = math.inf
        far = 1000.0 * self._u
        self.b = self.to_geodetic(far)

    def describe(self) -> dict:
        return {"type": self.kind, "name": self.name,
                "a_deg": [math.degrees(self.a[0]), math.degrees(self.a[1])],
                "heading_deg": math.degrees(self.heading)}


class CurveLine(GuidanceLine):
    """Polyline of geodetic points (lat, lon[, h]) in driving order.

    The lateral offset is the signed distance to the nearest point *on the
    segments* (interpolated, not nearest vertex). The heading blends from
    each segment's direction into the vertex tangents (the mean of the
    adjacent segment directions), so heading error is continuous on a
    densely sampled, smoothed curve (see `_heading_on`). Before the first and after the last
    vertex the end segments continue as straight rays (extend=True)."""

    kind = "curve"

    def __init__(self, points, name: str = "", extend: bool = True, blend: float = 2.0):
        self.blend = float(blend)
        pts = [tuple(float(v) for v in p) for p in points]
        if len(pts) < 2:
            raise LineError(f"a curve needs at least 2 points, got {len(pts)}")
        pts = [p if len(p) == 3 else (p[0], p[1], 0.0) for p in pts]
        super().__init__(pts[0], name, extend)
        self.points = pts
        xy = np.array([self.to_plane(p[0], p[1]) for p in pts])
        # drop repeated points (a recording at standstill)
        keep = [0]
        for i in range(1, len(xy)):
            if math.hypot(*(xy[i] - xy[keep[-1]])) > 1e-3:
                keep.append(i)
        xy = xy[keep]
        if len(xy) < 2:
            raise LineError("curve points are all at the same place")
        self.xy = xy
        d = np.diff(xy, axis=0)
        self._seg_len = np.hypot(d[:, 0], d[:, 1])
        self._seg_u = d / self._seg_len[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        seg_h = np.arctan2(d[:, 1], d[:, 0])
        self._seg_h = seg_h
        # vertex tangents: mean direction of the adjacent segments
        vt = np.empty(len(xy))
        vt[0], vt[-1] = seg_h[0], seg_h[-1]
        for i in range(1, len(xy) - 1):
            vt[i] = seg_h[i - 1] + 0.5 * wrap_pi(seg_h[i] - seg_h[i - 1])
        self._vt = vt

    @classmethod
    def from_recording(cls, points, spacing: float = 1.0, window: float = 5.0,
                       name: str = "", extend: bool = True) -> "CurveLine":
        """A curve from a recorded first pass: resampled every `spacing` m
        along the track and smoothed by a local quadratic fit over `window` m
        (the end points are kept)."""
        raw = cls(points, name=name, extend=extend)
        total = raw.length
        n = max(2, int(math.ceil(total / spacing)) + 1)
        s = np.linspace(0.0, total, n)
        res = np.array([raw._point_at(si) for si in s])
        half = max(1, int(round(window / spacing / 2)))
        if n >= 2 * half + 1:
            # local quadratic fit (Savitzky-Golay): removes the recording's
            # noise without shrinking curves as a moving average would
            sm = savgol_filter(res, 2 * half + 1, 2, axis=0, mode="interp")
            sm[0], sm[-1] = res[0], res[-1]
        else:
            sm = res
        geo = [raw.to_geodetic(p) for p in sm]
        return cls(geo, name=name, extend=extend)

    def _heading_on(self, i: int, t: float) -> tuple[float, float]:
        """Heading and curvature at distance t along segment i: the segment's
        own heading, blended linearly into the vertex tangents within
        `blend` (at most half the segment) of each vertex, so the heading is
        continuous along the curve and exact on long straight segments."""
        li = float(self._seg_len[i])
        b = min(0.5 * li, self.blend)
        hs = float(self._seg_h[i])
        if t < b:
            turn = wrap_pi(hs - self._vt[i])
            return self._vt[i] + (t / b) * turn, turn / b
        if t >= li - b:
            turn = wrap_pi(self._vt[i + 1] - hs)
            return hs + ((t - (li - b)) / b) * turn, turn / b
        return hs, 0.0

    def _point_at(self, s: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._seg_len) - 1))
        return self.xy[i] + self._seg_u[i] * (s - self._cum[i])

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def reference(self, p: np.ndarray) -> RefPoint:
        p = np.asarray(p, dtype=float)
        a = self.xy[:-1]
        u = self._seg_u
        rel = p - a
        t = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1]          # along each segment
        n_seg = len(self._seg_len)
        lo = np.zeros(n_seg)
        hi = self._seg_len.copy()
        if self.extend:
            lo[0] = -math.inf
            hi[-1] = math.inf
        tc = np.clip(t, lo, hi)
        foot = a + u * tc[:, None]
        dist = np.hypot(p[0] - foot[:, 0], p[1] - foot[:, 1])
        i = int(np.argmin(dist))
        ti = float(tc[i])
        li = float(self._seg_len[i])
        cross = float(-rel[i, 0] * u[i, 1] + rel[i, 1] * u[i, 0])   # + right of segment
        first_end = ti <= 0.0 and i == 0
        last_end = ti >= li and i == n_seg - 1
        if 0.0 < ti < li or first_end or last_end:
            # perpendicular foot on the segment, on an end ray, or beyond a
            # bounded end (then: offset from the end segment's line)
            y = cross
            if first_end and ti <= 0.0 or last_end and ti >= li:
                heading, k = float(self._seg_h[i]), 0.0
                ti = float(t[i])  # along-track continues beyond the ends
            else:
                heading, k = self._heading_on(i, ti)
        else:
            # the foot is an interior vertex (outside of a corner): distance to
            # the vertex, side of the vertex tangent (bisector of the corner)
            v = i if ti <= 0.0 else i + 1
            h = self._vt[v]
            rv = p - self.xy[v]
            side = -rv[0] * math.sin(h) + rv[1] * math.cos(h)
            y = math.copysign(float(dist[i]), side)
            heading = h
            # curvature at the vertex: the mean of the blends on either side
            k = 0.5 * (self._heading_on(v - 1, float(self._seg_len[v - 1]))[1]
                       + self._heading_on(v, 0.0)[1])
        return RefPoint(y, float(self._cum[i] + ti), wrap_2pi(heading), k)

    def describe(self) -> dict:
        return {"type": self.kind, "name": self.name, "points": len(self.points),
                "length_m": self.length}


class PivotLine(GuidanceLine):
    """Circle around a centre (lat, lon[, h]) with a radius [m]. Direction of
    the line is clockwise seen from above unless clockwise=False. Arc length is
    measured from north of the centre in the line's direction."""

    kind = "pivot"

    def __init__(self, centre, radius: float, clockwise: bool = True, name: str = ""):
        c = tuple(float(v) for v in centre)
        c = c if len(c) == 3 else (c[0], c[1], 0.0)
        if not (math.isfinite(radius) and radius > 0.5):
            raise LineError(f"pivot radius {radius!r} m must be > 0.5 m")
        super().__init__(c, name, True)
        self.centre = c
        self.radius = float(radius)
        self.clockwise = bool(clockwise)

    @property
    def length(self) -> float:
        return math.inf  # a circle has no end

    @property
    def closed(self) -> bool:
        return True

    def reference(self, p: np.ndarray) -> RefPoint:
        r = float(math.hypot(p[0], p[1]))
        beta = math.atan2(p[1], p[0]) if r > 1e-9 else 0.0   # bearing from the centre
        if self.clockwise:
            y = self.radius - r                 # centre is on the right
            heading = beta + math.pi / 2
            s = wrap_2pi(beta) * self.radius
            k = 1.0 / self.radius
        else:
            y = r - self.radius
            heading = beta - math.pi / 2
            s = wrap_2pi(-beta) * self.radius
            k = -1.0 / self.radius
        return RefPoint(y, s, wrap_2pi(heading), k)

    def lateral_limits(self) -> tuple[float, float]:
        # swath radius R - y (cw) or R + y (ccw) must stay above 1 m
        if self.clockwise:
            return (-math.inf, self.radius - 1.0)
        return (1.0 - self.radius, math.inf)

    def describe(self) -> dict:
        return {"type": self.kind, "name": self.name,
                "centre_deg": [math.degrees(self.centre[0]), math.degrees(self.centre[1])],
                "radius_m": self.radius, "clockwise": self.clockwise}


# ---------------------------------------------------------------------------
# Swaths


@dataclass(slots=True)
class Swaths:
    """Parallel swaths: spacing = width - overlap; swath k lies at the lateral
    offset y_k = k * spacing + offset from the reference line (+ right of the
    line direction). The active swath changes only when the control point is
    farther than spacing/2 + hysteresis from it."""

    width: float = 6.0
    overlap: float = 0.0
    offset: float = 0.0
    hysteresis: float | None = None   # [m]; default 10 % of the spacing

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width > 0):
            raise LineError(f"swath width {self.width!r} must be > 0")
        if not (0.0 <= self.overlap < self.width):
            raise LineError(f"overlap {self.overlap!r} must be in [0, width)")
        if self.hysteresis is not None and not (0.0 <= self.hysteresis < self.spacing / 2):
            raise LineError(f"swath hysteresis {self.hysteresis!r} must be in [0, spacing/2)")

    @property
    def spacing(self) -> float:
        return self.width - self.overlap

    @property
    def band(self) -> float:
        h = 0.1 * self.spacing if self.hysteresis is None else self.hysteresis
        return 0.5 * self.spacing + h

    def offset_of(self, k: int) -> float:
        return k * self.spacing + self.offset

    def nearest(self, y: float) -> int:
        return int(math.floor((y - self.offset) / self.spacing + 0.5))


@dataclass(slots=True)
class Track:
    """The control point against the active swath (conventions doc)."""

    xte: float              # + right of the swath line looking in the travel direction
    heading_error: float    # travel heading minus swath heading in the travel direction
    along_track: float      # arc length along the line's own direction [m]
    swath: int
    distance_to_end: float  # to the line's end ahead in the travel direction [m]
    reverse: bool           # travelling against the line's direction
    curvature: float        # curvature of the swath path in the travel direction [1/m]
    line_heading: float     # swath heading in the travel direction (plane) [rad]
    normal: np.ndarray = field(default_factory=lambda: np.zeros(2))  # unit xte direction, plane NE


class SwathTracker:
    """Keeps the active swath and the travel direction of one line.

    The direction of travel is compared with the line's heading; it flips
    only when the angle passes 90 deg by more than `direction_hysteresis`."""

    def __init__(self, line: GuidanceLine, swaths: Swaths | None = None,
                 direction_hysteresis: float = math.radians(10.0)):
        self.line = line
        self.swaths = swaths or Swaths()
        self.direction_hysteresis = direction_hysteresis
        self.active: int | None = None
        self.locked: int | None = None     # operator-picked swath
        self.reverse: bool | None = None
        self.shift = 0.0                   # operator shift [m], + right of line direction

    def pick(self, k: int | None) -> None:
        """Lock swath k (None: back to the nearest swath)."""
        if k is not None:
            self._check_offset(int(k))
        self.locked = None if k is None else int(k)
        if k is not None:
            self.active = int(k)

    def _check_offset(self, k: int) -> None:
        lo, hi = self.line.lateral_limits()
        yk = self.swaths.offset_of(k) + self.shift
        if not (lo <= yk <= hi):
            raise LineError(f"swath {k} (offset {yk:.2f} m) does not exist on this line")

    def _swath_for(self, y: float) -> int:
        sw = self.swaths
        yy = y - self.shift
        if self.locked is not None:
            return self.locked
        if self.active is None or abs(yy - sw.offset_of(self.active)) > sw.band:
            k = sw.nearest(yy)
            lo, hi = self.line.lateral_limits()
            while sw.offset_of(k) > hi:
                k -= 1
            while sw.offset_of(k) < lo:
                k += 1
            self.active = k
        return self.active

    def update(self, p: np.ndarray, heading: float) -> Track:
        """p: control point on the plane (north, east); heading: direction of
        travel on the plane [rad]."""
        ref = self.line.reference(p)
        k = self._swath_for(ref.y)
        yk = self.swaths.offset_of(k) + self.shift
        e_line = ref.y - yk
        diff = abs(wrap_pi(heading - ref.heading))
        if self.reverse is None:
            self.reverse = diff > math.pi / 2
        elif self.reverse and diff < math.pi / 2 - self.direction_hysteresis:
            self.reverse = False
        elif not self.reverse and diff > math.pi / 2 + self.direction_hysteresis:
            self.reverse = True
        # curvature of the offset curve: kappa / (1 - kappa y_k)
        k_ref = ref.curvature
        denom = 1.0 - k_ref * yk
        k_sw = k_ref / denom if abs(denom) > 1e-6 else 0.0
        rn = np.array([-math.sin(ref.heading), math.cos(ref.heading)])  # right of line dir
        length = self.line.length
        if self.reverse:
            line_heading = wrap_2pi(ref.heading + math.pi)
            xte = -e_line
            curvature = -k_sw
            dist_end = ref.s if math.isfinite(length) else math.inf
            normal = -rn
        else:
            line_heading = ref.heading
            xte = e_line
            curvature = k_sw
            dist_end = length - ref.s if math.isfinite(length) else math.inf
            normal = rn
        return Track(xte=xte, heading_error=wrap_pi(heading - line_heading),
                     along_track=ref.s, swath=k, distance_to_end=dist_end,
                     reverse=bool(self.reverse), curvature=curvature,
                     line_heading=line_heading, normal=normal)

    def locate(self, lat: float, lon: float, yaw: float) -> Track:
        """The same from a geodetic control point and a true heading."""
        p = self.line.to_plane(lat, lon)
        return self.update(p, self.line.heading_to_plane(lat, lon, yaw))
