"""Initial alignment: stationary detection, levelling, gyro bias, GNSS heading.

The paper's initial alignment (Geng et al. 2007, eq. 1-6), written for the
body frame FRD and the navigation frame NED (docs/conventions.md); the
derivation is in docs/derivations/alignment-and-gnss-filter.md.

- `StationaryDetector` (canav.nav.stationary) decides from windowed
  accelerometer and gyro statistics whether the vehicle is at rest.
- `level_from_specific_force` gives roll and pitch from the averaged specific
  force at rest (eq. 2-4); `level_from_specific_force_moving` does the same
  while moving, once the GNSS filter supplies the acceleration a^n
  (f^n = a^n - g^n) and a heading.
- `heading_from_velocity` is eq. 5 with its standard deviation.
- `Aligner` puts these together: it levels and estimates the gyro bias (eq. 6)
  from stationary data, levels from the GNSS acceleration when the start is not
  stationary, and takes the heading from GNSS velocity above a speed threshold.

Pure numerics: no I/O, SI units, angles in radians.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from canav.nav import attitude
from canav.nav.earth import OMEGA_IE, earth_rate_ned
from canav.nav.solution import NavState
from canav.nav.stationary import G_STANDARD, StationaryDetector, sample_ok
from canav.nav.validate import require
from canav.samples import ImuSample



@dataclass
class AlignmentConfig:
    """Every tunable of the alignment, with defaults for a tractor-mounted MEMS IMU."""

    # --- stationary detector (windowed statistics) ---
    window: float = 1.0                 # s, length of the statistics window
    min_window_samples: int = 5         # fewer samples in the window: undecided (not stationary)
    accel_std_max: float = 0.10         # m/s^2, per-axis std of f^b in the window
    accel_mag_tol: float = 0.20         # m/s^2, | |mean f^b| - g | allowed
    gyro_std_max: float = math.radians(0.5)   # rad/s, per-axis std of w_ib^b in the window
    gyro_mag_max: float = math.radians(2.0)   # rad/s, |mean w_ib^b| (Table 1 bias <= 0.4 deg/s/axis)
    gravity: float = G_STANDARD         # m/s^2, for the magnitude test (set_gravity refines it)
    max_gap: float = 0.5                # s, a larger step between IMU samples restarts the window
    speed_hint_max: float = 0.10        # m/s, an external speed above this vetoes "stationary"
    speed_hint_nsigma: float = 3.0      # ... and above this many of its own sigmas (GNSS speed noise)
    speed_hint_timeout: float = 1.0     # s, a speed hint older than this is ignored
    # --- levelling and gyro bias ---
    min_level_time: float = 1.0         # s of accumulated stationary data before levelling
    min_level_samples: int = 5
    relevel_time: float = 10.0          # s; a later stationary period replaces the levelling when it
                                        # has more samples than the current one or lasts this long
    guard: float = 0.3                  # s, newest stationary samples held back (motion onset)
    accel_noise_std: float = 0.01       # m/s^2, floor of the per-sample accel std (few samples)
    gyro_noise_std: float = math.radians(0.02)  # rad/s, floor of the per-sample gyro std
    accel_bias_std: float = 0.05        # m/s^2, unknown accelerometer bias -> level error floor
    gyro_bias_prior_std: float = math.radians(0.4)  # rad/s, Table 1, when no stationary data
    gyro_bias_stability_std: float = math.radians(0.01)  # rad/s, bias variation within a
                                        # stationary period (in quadrature with the standard error)
    # --- levelling while moving (from the GNSS filter's acceleration) ---
    motion_window: float = 0.5          # s of IMU data averaged around the GNSS epoch
    motion_rate_max: float = math.radians(5.0)  # rad/s, no motion levelling while rotating faster
    # --- heading from GNSS velocity (eq. 5) ---
    min_heading_speed: float = 1.0      # m/s, below it no heading is taken
    max_heading_std: float = math.radians(3.0)  # rad, a heading less certain than this is refused

    def __post_init__(self) -> None:
        require(self, positive=("window", "accel_std_max", "accel_mag_tol", "gyro_std_max", "gyro_mag_max",
                                "gravity", "max_gap", "speed_hint_timeout", "min_level_time", "relevel_time",
                                "motion_window", "motion_rate_max", "min_heading_speed", "max_heading_std"),
                non_negative=("speed_hint_max", "speed_hint_nsigma", "guard", "accel_noise_std",
                              "gyro_noise_std", "accel_bias_std", "gyro_bias_prior_std",
                              "gyro_bias_stability_std"),
                at_least_one=("min_window_samples", "min_level_samples"))


def level_from_specific_force(f_mean: np.ndarray) -> tuple[float, float]:
    """Roll and pitch [rad] of FRD w.r.t. NED from the specific force at rest.

    At rest f^n = -g^n = (0, 0, -g) and f^b = C_n^b f^n = g (sin pitch,
    -sin roll cos pitch, -cos roll cos pitch)  (eq. 2), hence
    pitch = asin(f_x / g)  (eq. 3) and roll = atan(f_y / f_z)  (eq. 4), taken
    here in the quadrant-safe forms pitch = atan2(f_x, hypot(f_y, f_z)) and
    roll = atan2(-f_y, -f_z), which use |f| for g and so are insensitive to
    an error in the gravity value and to a common scale error.
    """
    f = np.asarray(f_mean, dtype=float).reshape(3)
    if not np.all(np.isfinite(f)) or float(f @ f) == 0.0:
        raise ValueError(f"specific force must be finite and non-zero, got {f}")
    return _level(float(f[0]), float(f[1]), float(f[2]))


def _level(fx: float, fy: float, fz: float) -> tuple[float, float]:
    """level_from_specific_force of a checked (fx, fy, fz), as floats (the aligner
    runs it on every sample at rest)."""
    pitch = math.atan2(fx, math.hypot(fy, fz))   # eq. 3
    roll = math.atan2(-fy, -fz)                   # eq. 4
    return roll, pitch


def level_std(f_mean: np.ndarray, f_std: np.ndarray) -> tuple[float, float]:
    """1-sigma of (roll, pitch) from level_from_specific_force for independent
    per-axis errors `f_std` [m/s^2] of the mean specific force (first order)."""
    f = np.asarray(f_mean, dtype=float).reshape(3)
    s = np.asarray(f_std, dtype=float).reshape(3)
    return _level_std_of(f[0], f[1], f[2], s[0], s[1], s[2])      # numpy scalars: never raise


def _level_std_of(fx, fy, fz, s0, s1, s2) -> tuple[float, float]:
    """The formula of level_std, on Python floats or numpy scalars alike."""
    r2 = fy * fy + fz * fz
    n2 = r2 + fx * fx
    r = math.sqrt(r2)
    # roll = atan2(-fy, -fz): d/dfy = -fz/r2... magnitude |fz|/r2 and |fy|/r2
    roll_var = (fz * s1) ** 2 / r2**2 + (fy * s2) ** 2 / r2**2
    # pitch = atan2(fx, r): d/dfx = r/n2, d/dfy = -fx fy/(r n2), d/dfz = -fx fz/(r n2)
    pitch_var = (r * s0 / n2) ** 2 + (fx * fy * s1 / (r * n2)) ** 2 + (fx * fz * s2 / (r * n2)) ** 2
    return math.sqrt(roll_var), math.sqrt(pitch_var)


def _level_std(fx: float, fy: float, fz: float, s0: float, s1: float, s2: float) -> tuple[float, float]:
    """level_std of Python floats (the aligner runs it on every sample at rest): the
    same formula and operations (numpy's scalar ** 2 and Python's both call the C
    library's pow). Outside moderate magnitudes, where Python floats raise
    (division by zero, overflow of **) and numpy scalars do not, on numpy scalars."""
    if not (1e-20 < fy * fy + fz * fz and abs(fx) < 1e20 and abs(fy) < 1e20 and abs(fz) < 1e20
            and 0.0 <= s0 < 1e20 and 0.0 <= s1 < 1e20 and 0.0 <= s2 < 1e20):
        return level_std(np.array([fx, fy, fz]), np.array([s0, s1, s2]))
    return _level_std_of(fx, fy, fz, s0, s1, s2)


def level_from_specific_force_moving(f_b: np.ndarray, a_ned: np.ndarray, yaw: float,
                                     gravity: float) -> tuple[float, float]:
    """Roll and pitch [rad] while moving, from the mean specific force f^b, the
    vehicle's acceleration a^n (NED, e.g. from the GNSS filter), the heading and
    the magnitude of gravity.

    f^n = a^n - g^n with g^n = (0, 0, g), and f^b = C_n^b f^n with
    C_b^n = R_z(yaw) R_y(pitch) R_x(roll). With f^h = R_z(-yaw) f^n (the
    heading-aligned level frame): R_y(pitch) R_x(roll) f^b = f^h.
    The x row gives cos(pitch) f^h_x - sin(pitch) f^h_z = f^b_x
    (R_x leaves x unchanged), solved in closed form; roll then rotates
    (f^b_y, f^b_z) onto (w_y, w_z) with w = R_y(pitch)^T f^h.
    With a^n = 0 this reduces to level_from_specific_force.
    """
    fb = np.asarray(f_b, dtype=float).reshape(3)
    an = np.asarray(a_ned, dtype=float).reshape(3)
    if not (np.all(np.isfinite(fb)) and np.all(np.isfinite(an)) and math.isfinite(yaw)):
        raise ValueError("specific force, acceleration and yaw must be finite")
    fn = an - np.array([0.0, 0.0, gravity])
    cy, sy = math.cos(yaw), math.sin(yaw)
    fh = np.array([cy * fn[0] + sy * fn[1], -sy * fn[0] + cy * fn[1], fn[2]])
    # cos p * fhx - sin p * fhz = fbx  <=>  rho cos(p + alpha) = fbx,
    # cos alpha = fhx / rho, sin alpha = fhz / rho
    rho = math.hypot(fh[0], fh[2])
    if rho < 1e-6 * max(1.0, gravity):
        raise ValueError("specific force has no component in the heading's vertical plane (free fall?)")
    alpha = math.atan2(fh[2], fh[0])
    c = max(-1.0, min(1.0, fb[0] / rho))
    # two roots p = -alpha +- acos(c); the vehicle stands (|pitch| < 90 deg, z down):
    # take the one whose w_z has the sign of f^b's z-y plane rotation, i.e. the root
    # nearest the at-rest solution
    p_ref = math.atan2(fb[0], math.hypot(fb[1], fb[2]))
    cands = [attitude.wrap_pi(-alpha + math.acos(c)), attitude.wrap_pi(-alpha - math.acos(c))]
    pitch = min(cands, key=lambda p: abs(attitude.wrap_pi(p - p_ref)))
    cp, sp = math.cos(pitch), math.sin(pitch)
    # w = R_y(pitch)^T f^h
    wy = fh[1]
    wz = sp * fh[0] + cp * fh[2]
    # R_x(roll) (fby, fbz) = (wy, wz): roll = angle(w) - angle(f^b) in the y-z plane
    roll = attitude.wrap_pi(math.atan2(wz, wy) - math.atan2(fb[2], fb[1]))
    return roll, pitch


def heading_from_velocity(v_north: float, v_east: float, sigma_v) -> tuple[float, float]:
    """Heading (course) psi = atan(v_E / v_N)  (eq. 5, eq. 7) in [0, 2 pi), and its
    1-sigma [rad].

    `sigma_v` is either the 1-sigma of each horizontal velocity component [m/s]
    (isotropic: sigma_psi = sigma_v / speed) or the 2x2 covariance of (v_N, v_E).
    At zero speed the heading is undefined: (0.0, inf) is returned.
    """
    vn, ve = float(v_north), float(v_east)
    if not (math.isfinite(vn) and math.isfinite(ve)):
        raise ValueError(f"velocity must be finite, got ({vn}, {ve})")
    s2 = vn * vn + ve * ve
    if s2 == 0.0:
        return 0.0, math.inf
    yaw = attitude.wrap_2pi(math.atan2(ve, vn))  # eq. 5
    sv = np.asarray(sigma_v, dtype=float)
    if sv.ndim == 0:
        std = float(sv) / math.sqrt(s2)
    else:
        j = np.array([-ve, vn]) / s2  # d psi / d(v_N, v_E)
        std = math.sqrt(max(0.0, float(j @ sv.reshape(2, 2) @ j)))
    return yaw, std


class _Moments:
    """Running sums of 3-vectors for mean and sample std (Python floats: the
    same operations as on numpy arrays, without their per-call cost)."""

    __slots__ = ("n", "s", "ss", "t0", "t1")

    def __init__(self) -> None:
        self.n = 0
        self.s = [0.0, 0.0, 0.0]
        self.ss = [0.0, 0.0, 0.0]
        self.t0 = math.nan
        self.t1 = math.nan

    def add(self, t: float, v) -> None:
        if self.n == 0:
            self.t0 = t
        self.t1 = t
        self.n += 1
        x0, x1, x2 = float(v[0]), float(v[1]), float(v[2])
        s, ss = self.s, self.ss
        s[0] += x0
        s[1] += x1
        s[2] += x2
        ss[0] += x0 * x0
        ss[1] += x1 * x1
        ss[2] += x2 * x2

    def mean_floats(self) -> list[float]:
        n, s = self.n, self.s
        return [s[0] / n, s[1] / n, s[2] / n]

    def std_floats(self) -> list[float]:
        n = self.n
        if n < 2:
            return [0.0, 0.0, 0.0]
        return [math.sqrt(max((q - v * v / n) / (n - 1), 0.0)) for v, q in zip(self.s, self.ss)]

    @property
    def mean(self) -> np.ndarray:
        return np.array(self.mean_floats())

    @property
    def std(self) -> np.ndarray:
        return np.array(self.std_floats())

    @property
    def duration(self) -> float:
        return 0.0 if self.n == 0 else self.t1 - self.t0


class Aligner:
    """Levelling and gyro bias (eq. 2-6) from stationary data, levelling from the
    GNSS acceleration when the start is not stationary, heading from GNSS
    velocity (eq. 5).

    Feed every IMU sample to `add_imu`. Stationary samples are accumulated
    (the newest `cfg.guard` seconds are held back, so that the onset of motion
    does not leak in); once `min_level_time` of them are collected the aligner
    is levelled, and it keeps refining while the vehicle stays at rest. A new
    stationary period replaces the levelling (the tilt may have changed) once
    it is long enough; the gyro bias averages all stationary periods.

    Moving start: call `level_in_motion` with the GNSS filter's acceleration
    and heading; the aligner levels from the specific force averaged over the
    last `cfg.motion_window` seconds, corrected for f^n = a^n - g^n.
    Heading: `set_heading_from_velocity` (eq. 5) accepts it above
    `min_heading_speed`; the Navigator may instead pass a lever-arm corrected
    heading to `set_heading`.
    """

    def __init__(self, cfg: AlignmentConfig | None = None):
        self.cfg = cfg or AlignmentConfig()
        self.detector = StationaryDetector(self.cfg)
        self._recent: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._pending: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._acc = _Moments()        # specific force of the current stationary period
        self._gyr = _Moments()        # gyro of the current stationary period
        self._gyr_all = _Moments()    # gyro of every stationary period (bias is constant)
        self._was_stationary = False
        self._period = 0               # counts stationary periods
        self._level_period = -1        # the period behind the current levelling
        self.n_samples = 0
        self.t: float = math.nan
        # outputs
        self.levelled = False
        self.level_source: str | None = None   # "stationary" or "motion"
        self.roll = math.nan
        self.pitch = math.nan
        self.roll_std = math.inf
        self.pitch_std = math.inf
        self.gyro_bias = np.zeros(3)
        self.gyro_bias_std = np.full(3, self.cfg.gyro_bias_prior_std)
        self.gyro_bias_samples = 0
        self.yaw = math.nan
        self.yaw_std = math.inf
        self.stationary_samples = 0     # samples behind the current levelling
        self._earth_rate_removed = False

    # ------------------------------------------------------------------ state
    @property
    def heading_known(self) -> bool:
        return math.isfinite(self.yaw)

    @property
    def aligned(self) -> bool:
        return self.levelled and self.heading_known

    @property
    def stationary(self) -> bool:
        return self.detector.stationary

    @property
    def state(self) -> NavState:
        if self.n_samples == 0:
            return NavState.WAITING
        if not self.levelled:
            return NavState.LEVELLING
        if not self.heading_known:
            return NavState.HEADING_PENDING
        return NavState.NAVIGATING

    def set_gravity(self, g: float) -> None:
        """Local normal gravity (earth.gravity at the first fix) for the detector."""
        self.detector.set_gravity(g)

    def speed_hint(self, t: float, speed: float, speed_std: float = 0.0) -> None:
        """External speed (GNSS filter, wheel) and its 1-sigma: a vehicle
        creeping at constant velocity is otherwise indistinguishable from rest
        for the IMU. Pass the GNSS filter's speed sigma, else its noise at rest
        (a few cm/s) vetoes rest."""
        self.detector.speed_hint(t, speed, speed_std)

    # ------------------------------------------------------------------- IMU
    def add_imu(self, s: ImuSample) -> None:
        cfg = self.cfg
        ok = sample_ok(s)
        if ok:
            self.n_samples += 1
            self.t = s.t
            g = np.asarray(s.gyro, dtype=float)
            a = np.asarray(s.accel, dtype=float)
            self._recent.append((s.t, g, a))
            keep = max(cfg.motion_window, cfg.window) + 2.0
            while self._recent and s.t - self._recent[0][0] > keep:
                self._recent.popleft()
        stat = self.detector.update(s)
        if not stat:
            # motion (or bad data): drop the held-back samples, close the period
            self._pending.clear()
            self._was_stationary = False
            return
        if not self._was_stationary:
            # a new stationary period: the whole detector window was at rest
            self._acc = _Moments()
            self._gyr = _Moments()
            self._period += 1
            self._pending.clear()
            self._pending.extend(self.detector.window_samples)
            self._was_stationary = True
        else:
            self._pending.append((s.t, np.asarray(s.gyro, dtype=float), np.asarray(s.accel, dtype=float)))
        while self._pending and s.t - self._pending[0][0] > cfg.guard:
            t, g, a = self._pending.popleft()
            self._acc.add(t, a)
            self._gyr.add(t, g)
            self._gyr_all.add(t, g)
        self._refresh_stationary()

    def _refresh_stationary(self) -> None:
        cfg = self.cfg
        if self._gyr_all.n >= 2:
            n = self._gyr_all.n
            gn = cfg.gyro_noise_std
            self.gyro_bias = self._gyr_all.mean                      # eq. 6
            self._earth_rate_removed = False
            # standard error of the mean, the bias variation, and the Earth rate
            # (<= 7.3e-5 rad/s; in the mean until remove_earth_rate knows its
            # direction in the body)
            c = cfg.gyro_bias_stability_std**2
            e = OMEGA_IE**2 / 3.0
            bstd = []
            for v in self._gyr_all.std_floats():
                v = v if v >= gn else gn
                bstd.append(math.sqrt(v * v / n + c + e))
            self.gyro_bias_std = np.array(bstd)
            self.gyro_bias_samples = n
        new_period = self._period != self._level_period
        if new_period and self.levelled and self.level_source == "stationary" \
                and self._acc.n < self.stationary_samples and self._acc.duration < cfg.relevel_time:
            return   # a shorter later stop (or a false one during a slow pull-away): keep the levelling
        if self._acc.n >= cfg.min_level_samples and self._acc.duration >= cfg.min_level_time - 1e-9:
            fx, fy, fz = self._acc.mean_floats()
            if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)) \
                    or fx * fx + fy * fy + fz * fz == 0.0:
                level_from_specific_force(np.array([fx, fy, fz]))   # raises its ValueError
            roll, pitch = _level(fx, fy, fz)                         # eq. 3-4
            an = cfg.accel_noise_std
            sq = math.sqrt(self._acc.n)
            b2 = cfg.accel_bias_std**2
            s_tot = []
            for v in self._acc.std_floats():
                se = (v if v >= an else an) / sq                     # standard error of the mean
                s_tot.append(math.sqrt(se * se + b2))
            self.roll_std, self.pitch_std = _level_std(fx, fy, fz, *s_tot)
            self.roll, self.pitch = roll, pitch
            self.levelled = True
            self.level_source = "stationary"
            self.stationary_samples = self._acc.n
            self._level_period = self._period

    def remove_earth_rate(self, lat: float) -> bool:
        """Take the Earth rate out of the stationary gyro mean (eq. 6 measures
        w_ib^b = bias + C_n^b w_ie^n at rest), once roll, pitch and heading are
        known: bias -= C_n^b w_ie^n(lat). Its term leaves the sigma. Returns
        False (nothing changed) without stationary data, levelling or heading,
        or when already done for the current estimate."""
        if self._earth_rate_removed or self.gyro_bias_samples < 2 or not self.aligned \
                or self.level_source != "stationary" or not math.isfinite(lat):
            return False
        cbn = attitude.euler_to_dcm(self.roll, self.pitch, self.yaw)
        self.gyro_bias = self.gyro_bias - cbn.T @ earth_rate_ned(lat)
        var = self.gyro_bias_std**2 - OMEGA_IE**2 / 3.0
        # the heading error rotates the horizontal Earth rate: OMEGA cos L sigma_yaw
        var = var + (OMEGA_IE * math.cos(lat) * min(self.yaw_std, math.pi)) ** 2
        self.gyro_bias_std = np.sqrt(np.maximum(var, 0.0))
        self._earth_rate_removed = True
        return True

    # -------------------------------------------------------- moving start
    def level_in_motion(self, t: float, accel_ned: np.ndarray, yaw: float,
                        accel_cov: np.ndarray | None = None,
                        imu_to_antenna_b: np.ndarray | None = None) -> bool:
        """Level while moving: f^n = a^n - g^n.

        accel_ned  acceleration [m/s^2] of the vehicle at time t (NED), e.g. the
                   12-state filter's acceleration of the antenna
        yaw        heading [rad] at time t
        accel_cov  3x3 covariance of accel_ned (default: 0.05 m/s^2 per axis)
        imu_to_antenna_b  IMU -> point whose acceleration accel_ned is [m], FRD;
                   the centripetal term C_b^n (w x (w x l)) is removed with the
                   mean gyro rate and the attitude solved in a first pass
        Uses the IMU samples of the cfg.motion_window seconds up to t (IMU
        samples are kept for 2 s, so t may lag by a GNSS latency). Refused (False) when a stationary levelling exists, when
        the body rotates faster than cfg.motion_rate_max or too few samples are
        available. Gyro bias stays at zero with the Table 1 prior sigma.
        """
        cfg = self.cfg
        if self.levelled and self.level_source == "stationary":
            return False
        if not (math.isfinite(yaw) and np.all(np.isfinite(accel_ned))):
            return False
        t = float(t)
        win = [r for r in self._recent if t - cfg.motion_window - 1e-9 <= r[0] <= t + 1e-9]
        if len(win) < max(2, cfg.min_level_samples // 2):
            return False
        g_arr = np.array([r[1] for r in win])
        a_arr = np.array([r[2] for r in win])
        w = g_arr.mean(axis=0) - self.gyro_bias
        if float(np.linalg.norm(w)) > cfg.motion_rate_max:
            return False
        fb = a_arr.mean(axis=0)
        an = np.asarray(accel_ned, dtype=float).reshape(3)
        grav = self.detector.cfg.gravity
        try:
            roll, pitch = level_from_specific_force_moving(fb, an, yaw, grav)
            if imu_to_antenna_b is not None:
                l = np.asarray(imu_to_antenna_b, dtype=float).reshape(3)
                a_rel_b = np.cross(w, np.cross(w, l))   # acceleration of the point relative to the IMU
                for _ in range(2):
                    cbn = attitude.euler_to_dcm(roll, pitch, yaw)
                    roll, pitch = level_from_specific_force_moving(fb, an - cbn @ a_rel_b, yaw, grav)
        except ValueError:
            return False
        acov = np.eye(3) * 0.05**2 if accel_cov is None else np.asarray(accel_cov, dtype=float).reshape(3, 3)
        # errors: mean f^b noise, accelerometer bias, and a^n error rotated into body axes
        cbn = attitude.euler_to_dcm(roll, pitch, yaw)
        a_cov_b = cbn.T @ acov @ cbn
        se = np.maximum(a_arr.std(axis=0, ddof=1), cfg.accel_noise_std) / math.sqrt(len(win))
        s_tot = np.sqrt(se**2 + cfg.accel_bias_std**2 + np.diag(a_cov_b))
        f_equiv = np.array([grav * math.sin(pitch), -grav * math.sin(roll) * math.cos(pitch),
                            -grav * math.cos(roll) * math.cos(pitch)])
        self.roll_std, self.pitch_std = level_std(f_equiv, s_tot)
        self.roll, self.pitch = roll, pitch
        self.levelled = True
        self.level_source = "motion"
        self.stationary_samples = 0
        return True

    # -------------------------------------------------------------- heading
    def set_heading_from_velocity(self, v_north: float, v_east: float, sigma_v) -> bool:
        """Heading from GNSS velocity (eq. 5), accepted only above
        cfg.min_heading_speed and when its sigma <= cfg.max_heading_std."""
        speed = math.hypot(float(v_north), float(v_east))
        if not math.isfinite(speed) or speed < self.cfg.min_heading_speed:
            return False
        yaw, std = heading_from_velocity(v_north, v_east, sigma_v)
        return self.set_heading(yaw, std)

    def set_heading(self, yaw: float, yaw_std: float) -> bool:
        """Accept a heading [rad] and its sigma (e.g. from
        GnssDynamicFilter.course_to_heading); refused when too uncertain."""
        if not (math.isfinite(yaw) and math.isfinite(yaw_std)) or yaw_std > self.cfg.max_heading_std:
            return False
        self.yaw = attitude.wrap_2pi(yaw)
        self.yaw_std = float(yaw_std)
        return True

    def reset_heading(self) -> None:
        self.yaw = math.nan
        self.yaw_std = math.inf
