"""Strapdown INS mechanisation in the local-level NED frame at IMU rate.

State: attitude quaternion q_b^n (scalar first), velocity v^n (NED) and
geodetic position (lat, lon, h) of the IMU. One call of `step` integrates one
IMU sample over its own time step dt (irregular intervals are normal; the
paper's IMU "does not guarantee accuracy in the sampling rates").

Each sample is taken as the *mean* angular rate and specific force over the
interval (t_prev, t] that ends at its time stamp (a 10 Hz MEMS IMU averages
internally), so its increments are dtheta = w dt and dv = f dt. With
`coning_sculling` the two-sample corrections that use the previous interval's
increments are added (docs/derivations/ins-filter.md, section "Mechanisation"):

    coning     dtheta += dtheta_prev x dtheta / 12
    rotation   dv     += dtheta x dv / 2
    sculling   dv     += (dtheta_prev x dv + dv_prev x dtheta) / 12

Attitude:  q_b^n(k) = q(-w_in^n dt) * q_b^n(k-1) * q(dtheta),   w_in^n = w_ie^n + w_en^n
Velocity:  v(k) = v(k-1) + (I - [w_in^n dt x]/2) C_b^n(k-1) dv + (g^n - (2 w_ie^n + w_en^n) x v(k-1)) dt
           (the first factor is the navigation frame's rotation over half the interval)
Position:  trapezoidal: L += (v_N(k-1) + v_N(k)) dt / (2 (R_m + h)),
           lambda += (v_E(k-1) + v_E(k)) dt / (2 (R_n + h) cos L), h -= (v_D(k-1) + v_D(k)) dt / 2

The inner loop is written with Python floats (no numpy) because it runs for
every IMU sample: numpy's per-call overhead would dominate 3-vectors.
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav import attitude, earth

_OM = earth.OMEGA_IE
# fields of Strapdown.snapshot(): (lat, lon, h, vN, vE, vD, q0, q1, q2, q3)
SNAP_LAT, SNAP_LON, SNAP_H = 0, 1, 2
SNAP_VEL = slice(3, 6)
SNAP_Q = slice(6, 10)

_empty = np.empty


def vec3(x: float, y: float, z: float) -> np.ndarray:
    """np.array([x, y, z]), built in place (~40 % faster: per-sample outputs)."""
    v = _empty(3)
    v[0] = x
    v[1] = y
    v[2] = z
    return v


class Strapdown:
    """Mechanisation of one IMU (position = the IMU's position)."""

    __slots__ = ("lat", "lon", "h", "vn", "ve", "vd", "q0", "q1", "q2", "q3",
                 "coning_sculling", "gap_limit", "_prev", "_g", "_g_lat", "_g_h",
                 "_rm", "_rn", "acc_dt", "_af0", "_af1", "_af2", "_aw0", "_aw1", "_aw2",
                 "last_fn", "t_steps")

    def __init__(self, lat: float, lon: float, h: float, vel_ned, q_bn,
                 coning_sculling: bool = True, gap_limit: float = 0.5):
        self.lat, self.lon, self.h = float(lat), float(lon), float(h)
        v = [float(x) for x in vel_ned]
        self.vn, self.ve, self.vd = v
        q = attitude.quat_normalise(np.asarray(q_bn, dtype=float))
        self.q0, self.q1, self.q2, self.q3 = (float(x) for x in q)
        if not all(math.isfinite(x) for x in (self.lat, self.lon, self.h, self.vn, self.ve, self.vd)):
            raise ValueError("initial position and velocity must be finite")
        self.coning_sculling = bool(coning_sculling)
        self.gap_limit = float(gap_limit)
        self._prev = None  # (dtheta, dv) of the previous interval
        self._g_lat = math.nan
        self._g_h = math.nan
        self._g = 0.0
        self._rm = self._rn = 0.0
        self._refresh_earth()
        # accumulators for the error-state filter's transition over several samples
        self.acc_dt = 0.0
        self._af0 = self._af1 = self._af2 = 0.0   # sum of f^n dt
        self._aw0 = self._aw1 = self._aw2 = 0.0   # sum of w_ib^b dt (corrected)
        self.last_fn = (0.0, 0.0, 0.0)
        self.t_steps = 0

    # ------------------------------------------------------------------ helpers
    def _refresh_earth(self) -> None:
        if not (abs(self.lat - self._g_lat) <= 1e-7 and abs(self.h - self._g_h) <= 0.5):
            self._g = earth.gravity(self.lat, self.h)
            self._rm, self._rn = earth.radii(self.lat)
            self._g_lat, self._g_h = self.lat, self.h

    @property
    def gravity(self) -> float:
        return self._g

    @property
    def radii(self) -> tuple[float, float]:
        return self._rm, self._rn

    @property
    def q(self) -> np.ndarray:
        return np.array([self.q0, self.q1, self.q2, self.q3])

    @property
    def vel(self) -> np.ndarray:
        return np.array([self.vn, self.ve, self.vd])

    def dcm(self) -> np.ndarray:
        """C_b^n (attitude.quat_to_dcm of q, from the floats without the 4-array)."""
        return attitude.quat_to_dcm((self.q0, self.q1, self.q2, self.q3))

    def dcm_rows(self) -> tuple:
        """C_b^n as nine floats (row major)."""
        w, x, y, z = self.q0, self.q1, self.q2, self.q3
        return (w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),
                2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
                2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z)

    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) with yaw in [0, 2 pi)."""
        w, x, y, z = self.q0, self.q1, self.q2, self.q3
        c20 = 2 * (x * z - w * y)
        c21 = 2 * (y * z + w * x)
        c22 = w * w - x * x - y * y + z * z
        c10 = 2 * (x * y + w * z)
        c00 = w * w + x * x - y * y - z * z
        pitch = math.asin(max(-1.0, min(1.0, -c20)))
        roll = math.atan2(c21, c22)
        yaw = attitude.wrap_2pi(math.atan2(c10, c00))
        return roll, pitch, yaw

    @staticmethod
    def euler_from_rows(c: tuple) -> tuple[float, float, float]:
        """(roll, pitch, yaw) from dcm_rows() (the same arithmetic as euler(), for a
        caller that needs both)."""
        pitch = math.asin(max(-1.0, min(1.0, -c[6])))
        roll = math.atan2(c[7], c[8])
        yaw = attitude.wrap_2pi(math.atan2(c[3], c[0]))
        return roll, pitch, yaw

    def earth_rate(self) -> tuple[float, float, float]:
        return (_OM * math.cos(self.lat), 0.0, -_OM * math.sin(self.lat))

    def transport_rate(self) -> tuple[float, float, float]:
        rnh = self._rn + self.h
        return (self.ve / rnh, -self.vn / (self._rm + self.h), -self.ve * math.tan(self.lat) / rnh)

    def forward_speed(self, c: tuple | None = None) -> float:
        """The IMU's velocity along body x (c: dcm_rows() when the caller has them)."""
        c = self.dcm_rows() if c is None else c
        return c[0] * self.vn + c[3] * self.ve + c[6] * self.vd

    def rate_nb(self, w_ib, c: tuple) -> np.ndarray:
        """w_nb^b = w_ib^b - C_n^b w_in^n for the corrected rate w_ib and c = dcm_rows()."""
        # earth_rate() + transport_rate(), written out (the same operations): this runs per sample
        lat = self.lat
        rnh = self._rn + self.h
        inx = _OM * math.cos(lat) + self.ve / rnh
        iny = -self.vn / (self._rm + self.h)
        inz = -_OM * math.sin(lat) + -self.ve * math.tan(lat) / rnh
        return vec3(w_ib[0] - (c[0] * inx + c[3] * iny + c[6] * inz),
                    w_ib[1] - (c[1] * inx + c[4] * iny + c[7] * inz),
                    w_ib[2] - (c[2] * inx + c[5] * iny + c[8] * inz))

    def accel_ned(self, f_b, c: tuple) -> np.ndarray:
        """Acceleration C_b^n f^b + g^n (NED) for the corrected specific force f_b and c = dcm_rows()."""
        fx, fy, fz = f_b[0], f_b[1], f_b[2]
        return vec3(c[0] * fx + c[1] * fy + c[2] * fz,
                    c[3] * fx + c[4] * fy + c[5] * fz,
                    c[6] * fx + c[7] * fy + c[8] * fz + self._g)

    def reset_history(self) -> None:
        """Forget the previous interval (after a gap or a fault)."""
        self._prev = None

    # --------------------------------------------------------------------- step
    def step(self, w, f, dt: float) -> bool:
        """Integrate one sample: corrected mean angular rate w_ib^b [rad/s] and
        specific force f^b [m/s^2] over dt [s]. Returns True when dt exceeds
        gap_limit (the caller flags it). dt <= 0 or non-finite raises ValueError."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"IMU time step must be positive and finite, got {dt}")
        wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
        fx, fy, fz = float(f[0]), float(f[1]), float(f[2])
        ax, ay, az = wx * dt, wy * dt, wz * dt      # dtheta
        ux, uy, uz = fx * dt, fy * dt, fz * dt      # dv (body)
        # rotation compensation: dtheta x dv / 2
        rx = 0.5 * (ay * uz - az * uy)
        ry = 0.5 * (az * ux - ax * uz)
        rz = 0.5 * (ax * uy - ay * ux)
        prev = self._prev
        if prev is not None and self.coning_sculling:
            px, py, pz, pu, pv, pw = prev
            # sculling (dtheta_prev x dv + dv_prev x dtheta) / 12
            rx += ((py * uz - pz * uy) + (pv * az - pw * ay)) / 12.0
            ry += ((pz * ux - px * uz) + (pw * ax - pu * az)) / 12.0
            rz += ((px * uy - py * ux) + (pu * ay - pv * ax)) / 12.0
            # coning dtheta_prev x dtheta / 12
            cx = (py * az - pz * ay) / 12.0
            cy = (pz * ax - px * az) / 12.0
            cz = (px * ay - py * ax) / 12.0
        else:
            cx = cy = cz = 0.0
        self._prev = (ax, ay, az, ux, uy, uz)
        ux += rx
        uy += ry
        uz += rz
        ax += cx
        ay += cy
        az += cz

        lat, h = self.lat, self.h
        sl, cl = math.sin(lat), math.cos(lat)
        rm, rn = self._rm, self._rn
        rmh, rnh = rm + h, rn + h
        vn, ve, vd = self.vn, self.ve, self.vd
        # Earth rate and transport rate in NED
        iex, iez = _OM * cl, -_OM * sl
        enx, eny, enz = ve / rnh, -vn / rmh, -ve * sl / (cl * rnh)

        # --- velocity (uses C_b^n at the start of the interval) ---
        w0, x0, y0, z0 = self.q0, self.q1, self.q2, self.q3
        c00 = w0 * w0 + x0 * x0 - y0 * y0 - z0 * z0
        c01 = 2 * (x0 * y0 - w0 * z0)
        c02 = 2 * (x0 * z0 + w0 * y0)
        c10 = 2 * (x0 * y0 + w0 * z0)
        c11 = w0 * w0 - x0 * x0 + y0 * y0 - z0 * z0
        c12 = 2 * (y0 * z0 - w0 * x0)
        c20 = 2 * (x0 * z0 - w0 * y0)
        c21 = 2 * (y0 * z0 + w0 * x0)
        c22 = w0 * w0 - x0 * x0 - y0 * y0 + z0 * z0
        dn = c00 * ux + c01 * uy + c02 * uz
        de = c10 * ux + c11 * uy + c12 * uz
        dd = c20 * ux + c21 * uy + c22 * uz
        # navigation-frame rotation over the interval: dv^n -= (w_in dt) x dv^n / 2
        hx, hy, hz = 0.5 * (iex + enx) * dt, 0.5 * eny * dt, 0.5 * (iez + enz) * dt
        dn, de, dd = (dn - (hy * dd - hz * de), de - (hz * dn - hx * dd), dd - (hx * de - hy * dn))
        # Coriolis (2 w_ie + w_en) x v
        ox, oy, oz = 2 * iex + enx, eny, 2 * iez + enz
        corx = oy * vd - oz * ve
        cory = oz * vn - ox * vd
        corz = ox * ve - oy * vn
        vn1 = vn + dn - corx * dt
        ve1 = ve + de - cory * dt
        vd1 = vd + dd + (self._g - corz) * dt

        # --- attitude: body increment on the right, navigation-frame rotation on the left
        a2 = ax * ax + ay * ay + az * az
        if a2 < 1e-10:
            bw, bs = 1.0 - a2 / 8.0, 0.5 - a2 / 48.0
        else:
            an = math.sqrt(a2)
            bw, bs = math.cos(0.5 * an), math.sin(0.5 * an) / an
        bx, by, bz = bs * ax, bs * ay, bs * az
        # q * qb (attitude.quat_multiply and quat_normalise, inlined: this runs at the IMU rate)
        w1 = w0 * bw - x0 * bx - y0 * by - z0 * bz
        x1 = w0 * bx + x0 * bw + y0 * bz - z0 * by
        y1 = w0 * by - x0 * bz + y0 * bw + z0 * bx
        z1 = w0 * bz + x0 * by - y0 * bx + z0 * bw
        # qn = q(-w_in dt): |w_in dt| < 1e-5 rad, second-order series is exact to 1e-20
        zx, zy, zz = -(iex + enx) * dt, -eny * dt, -(iez + enz) * dt
        z2 = zx * zx + zy * zy + zz * zz
        nw, ns = 1.0 - z2 / 8.0, 0.5 - z2 / 48.0
        nx, ny, nz = ns * zx, ns * zy, ns * zz
        w2 = nw * w1 - nx * x1 - ny * y1 - nz * z1
        x2 = nw * x1 + nx * w1 + ny * z1 - nz * y1
        y2 = nw * y1 - nx * z1 + ny * w1 + nz * x1
        z2q = nw * z1 + nx * y1 - ny * x1 + nz * w1
        nrm = 1.0 / math.sqrt(w2 * w2 + x2 * x2 + y2 * y2 + z2q * z2q)
        if w2 < 0.0:
            nrm = -nrm
        self.q0, self.q1, self.q2, self.q3 = w2 * nrm, x2 * nrm, y2 * nrm, z2q * nrm

        # --- position, trapezoidal ---
        self.lat = lat1 = lat + 0.5 * (vn + vn1) * dt / rmh
        self.lon = self.lon + 0.5 * (ve + ve1) * dt / (rnh * cl)
        self.h = h1 = h - 0.5 * (vd + vd1) * dt
        self.vn, self.ve, self.vd = vn1, ve1, vd1
        if not (abs(lat1 - self._g_lat) <= 1e-7 and abs(h1 - self._g_h) <= 0.5):
            self._refresh_earth()

        # accumulators for the filter (f^n dt, w dt)
        self._af0 += dn
        self._af1 += de
        self._af2 += dd
        self._aw0 += wx * dt
        self._aw1 += wy * dt
        self._aw2 += wz * dt
        self.acc_dt += dt
        self.last_fn = (fx, fy, fz)
        self.t_steps += 1
        return dt > self.gap_limit

    def take_accumulated(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(sum dt, mean f^n, mean w_ib^b) since the last call; resets the sums."""
        dt = self.acc_dt
        if dt > 0:
            fn = np.array([self._af0 / dt, self._af1 / dt, self._af2 / dt])
            w = np.array([self._aw0 / dt, self._aw1 / dt, self._aw2 / dt])
        else:
            fn = np.zeros(3)
            w = np.zeros(3)
        self.acc_dt = 0.0
        self._af0 = self._af1 = self._af2 = 0.0
        self._aw0 = self._aw1 = self._aw2 = 0.0
        return dt, fn, w

    # -------------------------------------------------------------- feedback
    def correct(self, phi, dv, dr) -> None:
        """Closed-loop feedback of estimated errors (computed minus true):
        C_b^n <- (I + [phi x]) C_b^n, v <- v - dv, r <- r - dr (dr in NED metres)."""
        px, py, pz = float(phi[0]), float(phi[1]), float(phi[2])
        a2 = px * px + py * py + pz * pz
        if a2 < 1e-10:
            cw, cs = 1.0 - a2 / 8.0, 0.5 - a2 / 48.0
        else:
            an = math.sqrt(a2)
            cw, cs = math.cos(0.5 * an), math.sin(0.5 * an) / an
        self.q0, self.q1, self.q2, self.q3 = attitude.quat_normalise(attitude.quat_multiply(
            (cw, cs * px, cs * py, cs * pz), (self.q0, self.q1, self.q2, self.q3)))
        self.vn -= float(dv[0])
        self.ve -= float(dv[1])
        self.vd -= float(dv[2])
        rmh, rnh = self._rm + self.h, self._rn + self.h
        self.lat -= float(dr[0]) / rmh
        self.lon -= float(dr[1]) / (rnh * math.cos(self.lat))
        self.h += float(dr[2])
        self._refresh_earth()

    def set_state(self, lat=None, lon=None, h=None, vel_ned=None, q_bn=None) -> None:
        if lat is not None:
            self.lat = float(lat)
        if lon is not None:
            self.lon = float(lon)
        if h is not None:
            self.h = float(h)
        if vel_ned is not None:
            self.vn, self.ve, self.vd = (float(x) for x in vel_ned)
        if q_bn is not None:
            q = attitude.quat_normalise(np.asarray(q_bn, dtype=float))
            self.q0, self.q1, self.q2, self.q3 = (float(x) for x in q)
        self._refresh_earth()

    def snapshot(self) -> tuple:
        """(lat, lon, h, vN, vE, vD, q0, q1, q2, q3): fields SNAP_LAT ... SNAP_Q."""
        return (self.lat, self.lon, self.h, self.vn, self.ve, self.vd,
                self.q0, self.q1, self.q2, self.q3)

    def restore(self, snap: tuple) -> None:
        (self.lat, self.lon, self.h, self.vn, self.ve, self.vd,
         self.q0, self.q1, self.q2, self.q3) = snap
        self._prev = None
        self._refresh_earth()
