"""A scripted tractor field run with exact truth.

The run: a stationary start, then parallel passes of a row-crop field joined
by headland U-turns, optionally a reverse manoeuvre in a pass, and a stop at
the end. Everything is smooth by construction:

* the path's curvature kappa(s) is a function of arc length s that is
  C2-continuous: straight passes carry small steering wiggles (a lateral
  deviation y(sigma) windowed by sin^3 so that y, y', y'' vanish at both ends
  of the pass), each headland U-turn is two 90 deg curves (curvature ramped
  with the quintic smootherstep, a clothoid-like transition, then held) joined
  by a short straight, so the next pass starts exactly one swath over;
* the speed is a function of time made of constants and quintic smootherstep
  ramps (continuous acceleration and jerk);
* heading and position follow by integration on a fine time grid, yaw rate
  is kappa(s) * v exactly, and canav.sim.kinematics turns the path into the
  truth on the terrain.

Pass k runs along the field heading + k * pi, one swath width w further to the
side of the first turn. The guidance line is the first pass's nominal line
from A (the start point) to B (pass_length along the field heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from canav.nav import earth
from canav.sim.kinematics import Terrain, TruthSeries, build_truth

DEFAULT_PASS_SPEEDS = (3.0, 2.5, 3.5, 2.0, 2.75, 3.25)


def smootherstep(x):
    """6x^5 - 15x^4 + 10x^3 on [0, 1], clipped: zero first and second
    derivatives at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def smootherstep_dot(x):
    inside = (x > 0.0) & (x < 1.0)
    x = np.clip(x, 0.0, 1.0)
    return np.where(inside, 30.0 * x * x * (x - 1.0) ** 2, 0.0)


def smootherstep_integral(x):
    """Integral of smootherstep from 0 to x (x in [0, 1]): x^6 - 3x^5 + 2.5x^4."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 4 * (x * (x - 3.0) + 2.5)


@dataclass
class FieldConfig:
    """Geometry and speeds of the scripted run (all SI; angles in radians)."""

    lat0: float = math.radians(-33.9)      # point A (start of the first pass)
    lon0: float = math.radians(151.2)
    h0: float = 40.0                       # ellipsoidal height of the ground at A
    field_heading: float = math.radians(30.0)
    passes: int = 4
    pass_length: float = 300.0
    swath_width: float = 6.0
    first_turn: int = 1                    # +1 right, -1 left
    pass_speeds: tuple = DEFAULT_PASS_SPEEDS   # cycled over the passes [m/s]
    turn_yaw_rate: float = math.radians(17.0)  # peak yaw rate in headland turns
    turn_ramp_length: float = 1.0          # curvature transition length [m]
    turn_min_straight: float = 0.3         # straight between the two 90 deg curves [m]
    max_accel: float = 0.4                 # peak longitudinal acceleration [m/s^2]
    stationary_time: float = 30.0
    end_stationary_time: float = 5.0
    wiggle_amplitude: float = 0.05         # lateral steering wiggle [m]
    wiggle_wavelength: float = 30.0        # [m]
    terrain_slope_deg: float = 4.0         # largest terrain slope
    terrain_seed: int = 7
    reverse: tuple = ()                    # ((pass index, distance [m]), ...): stop mid-pass, back up, go on
    reverse_speed: float = 1.0
    pause: float = 2.0                     # standstill before/after reversing [s]
    dt: float = 0.002                      # fine grid of the truth [s]


@dataclass
class FieldLine:
    """The field's guidance line: the first pass, A -> B, and the swath width."""

    lat_a: float
    lon_a: float
    lat_b: float
    lon_b: float
    heading: float
    swath_width: float
    height: float = 0.0


@dataclass
class PassInfo:
    index: int
    s_start: float     # arc length where the pass's straight starts
    s_end: float
    heading: float


@dataclass
class FieldRun:
    truth: TruthSeries
    line: FieldLine
    passes: list
    terrain: Terrain
    s: np.ndarray           # arc length of the control point on the truth grid
    turn_speed: float
    turn_curvature: float


# --------------------------------------------------------------------------- geometry
def _quarter_curvature(sigma, kmax, ramp, hold):
    """Curvature of a 90 deg curve at arc length sigma in [0, 2 ramp + hold]."""
    sigma = np.asarray(sigma, dtype=float)
    total = 2.0 * ramp + hold
    up = kmax * smootherstep(sigma / ramp)
    down = kmax * smootherstep((total - sigma) / ramp)
    k = np.where(sigma < ramp, up, np.where(sigma <= ramp + hold, kmax, down))
    return np.where((sigma < 0.0) | (sigma > total), 0.0, k)


def _quarter_hold(kmax, ramp):
    # heading change kmax * (ramp + hold) = pi / 2 (each ramp integrates to ramp/2)
    return math.pi / (2.0 * kmax) - ramp


def _quarter_advance(kmax, ramp) -> float:
    """Forward advance a (= lateral shift b, by symmetry) of the 90 deg curve."""
    hold = _quarter_hold(kmax, ramp)
    total = 2.0 * ramp + hold
    sig = np.linspace(0.0, total, 4001)
    k = _quarter_curvature(sig, kmax, ramp, hold)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(sig))])
    c = np.cos(psi)
    return float(np.sum(0.5 * (c[1:] + c[:-1]) * np.diff(sig)))


def design_uturn(swath: float, ramp: float, min_straight: float):
    """Peak curvature and middle straight of a U-turn one swath wide:
    2 a + d = swath with a the advance of each 90 deg curve."""
    k_hi = math.pi / (2.0 * ramp) * 0.999
    if 2.0 * _quarter_advance(k_hi, ramp) + min_straight > swath:
        raise ValueError(f"swath width {swath} m too narrow for a U-turn with {ramp} m "
                         "curvature ramps; shorten turn_ramp_length")
    k_lo = 1e-3
    target = swath - min_straight
    if 2.0 * _quarter_advance(k_lo, ramp) < target:
        k_lo = k_hi = k_lo
    for _ in range(60):
        km = 0.5 * (k_lo + k_hi)
        if 2.0 * _quarter_advance(km, ramp) > target:
            k_lo = km
        else:
            k_hi = km
    kmax = 0.5 * (k_lo + k_hi)
    straight = swath - 2.0 * _quarter_advance(kmax, ramp)
    return kmax, straight


def _wiggle(sigma, length, amplitude, wavelength):
    """Heading deviation y' and curvature y'' of the lateral wiggle
    y = A sin^3(pi sigma / L) sin(2 pi m sigma / L) (m whole cycles per pass)."""
    if amplitude == 0.0 or length <= 0.0:
        z = np.zeros_like(sigma)
        return z, z
    m = max(1, round(length / wavelength))
    a = math.pi / length
    bq = 2.0 * math.pi * m / length
    sa, ca = np.sin(a * sigma), np.cos(a * sigma)
    sb, cb = np.sin(bq * sigma), np.cos(bq * sigma)
    g = sa ** 3
    g1 = 3.0 * a * sa * sa * ca
    g2 = 3.0 * a * a * sa * (2.0 * ca * ca - sa * sa)
    h, h1, h2 = sb, bq * cb, -bq * bq * sb
    inside = (sigma >= 0.0) & (sigma <= length)
    y1 = amplitude * (g1 * h + g * h1)
    y2 = amplitude * (g2 * h + 2.0 * g1 * h1 + g * h2)
    return np.where(inside, y1, 0.0), np.where(inside, y2, 0.0)


class _Geometry:
    """Curvature kappa(s) of the whole run."""

    def __init__(self, cfg: FieldConfig, kmax: float, straight: float):
        self.cfg = cfg
        self.kmax = kmax
        self.ramp = cfg.turn_ramp_length
        self.hold = _quarter_hold(kmax, self.ramp)
        self.quarter = 2.0 * self.ramp + self.hold
        self.straight = straight
        self.turn_length = 2.0 * self.quarter + straight
        self.period = cfg.pass_length + self.turn_length
        self.passes = [PassInfo(k, k * self.period, k * self.period + cfg.pass_length,
                                (cfg.field_heading + k * math.pi) % (2.0 * math.pi))
                       for k in range(cfg.passes)]

    def curvature(self, s):
        cfg = self.cfg
        s = np.asarray(s, dtype=float)
        k = np.clip(np.floor(s / self.period), 0, cfg.passes - 1)
        sigma = s - k * self.period
        _, wig = _wiggle(sigma, cfg.pass_length, cfg.wiggle_amplitude, cfg.wiggle_wavelength)
        # turn after pass k turns to first_turn * (-1)^k
        direction = cfg.first_turn * np.where(k % 2 == 0, 1.0, -1.0)
        u = sigma - cfg.pass_length
        q1 = _quarter_curvature(u, self.kmax, self.ramp, self.hold)
        q2 = _quarter_curvature(u - self.quarter - self.straight, self.kmax, self.ramp, self.hold)
        in_turn = (u > 0.0) & (k < cfg.passes - 1)
        return np.where(in_turn, direction * (q1 + q2), wig)


# --------------------------------------------------------------------------- speed
class _SpeedPlan:
    """Speed over time: a list of pieces (duration, v_start, v_end); a piece
    with v_start != v_end is a smootherstep ramp."""

    def __init__(self):
        self.pieces: list[tuple[float, float, float]] = []

    def add(self, duration, v0, v1):
        if duration > 0.0:
            self.pieces.append((float(duration), float(v0), float(v1)))

    @staticmethod
    def ramp_time(v0, v1, amax):
        return max(1.0, 1.875 * abs(v1 - v0) / amax)   # smootherstep peak slope 15/8

    def ramp(self, v0, v1, amax) -> float:
        """Add a ramp and return the distance it covers."""
        dur = self.ramp_time(v0, v1, amax)
        self.add(dur, v0, v1)
        return 0.5 * (v0 + v1) * dur

    def const_distance(self, v, dist):
        if dist < -1e-9:
            raise ValueError("field too short for its speed ramps; lengthen pass_length")
        if dist > 0.0:
            self.add(dist / abs(v), v, v)

    def evaluate(self, t):
        """v, dv/dt and s at times t (arrays)."""
        durations = np.array([p[0] for p in self.pieces])
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        v0 = np.array([p[1] for p in self.pieces])
        v1 = np.array([p[2] for p in self.pieces])
        dist = 0.5 * (v0 + v1) * durations
        s_starts = np.concatenate([[0.0], np.cumsum(dist)])
        i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        tau = np.clip((t - starts[i]) / durations[i], 0.0, 1.0)
        dv = v1[i] - v0[i]
        v = v0[i] + dv * smootherstep(tau)
        vdot = dv * smootherstep_dot(tau) / durations[i]
        s = s_starts[i] + durations[i] * (v0[i] * tau + dv * smootherstep_integral(tau))
        return v, vdot, s

    @property
    def duration(self) -> float:
        return float(sum(p[0] for p in self.pieces))


def _plan_speed(cfg: FieldConfig, v_turn: float, turn_length: float) -> _SpeedPlan:
    plan = _SpeedPlan()
    plan.add(cfg.stationary_time, 0.0, 0.0)
    reverse = {int(k): float(d) for k, d in cfg.reverse}
    for k in range(cfg.passes):
        vk = float(cfg.pass_speeds[k % len(cfg.pass_speeds)])
        v_in = 0.0 if k == 0 else v_turn
        v_out = 0.0 if k == cfg.passes - 1 else v_turn
        if k in reverse:
            d_back = reverse[k]
            d = plan.ramp(v_in, vk, cfg.max_accel)
            # the stop mid-pass: ramp down ending at the pass's middle
            d_stop = 0.5 * vk * plan.ramp_time(vk, 0.0, cfg.max_accel)
            plan.const_distance(vk, 0.5 * cfg.pass_length - d - d_stop)
            plan.ramp(vk, 0.0, cfg.max_accel)
            plan.add(cfg.pause, 0.0, 0.0)
            vr = -abs(cfg.reverse_speed)
            d_r = -2.0 * plan.ramp_time(0.0, vr, cfg.max_accel) * 0.5 * vr
            if d_back < d_r:
                raise ValueError(f"reverse distance {d_back} m shorter than its ramps ({d_r:.1f} m)")
            plan.ramp(0.0, vr, cfg.max_accel)
            plan.const_distance(vr, d_back - d_r)
            plan.ramp(vr, 0.0, cfg.max_accel)
            plan.add(cfg.pause, 0.0, 0.0)
            d2 = plan.ramp(0.0, vk, cfg.max_accel)
            d_out = 0.5 * (vk + v_out) * plan.ramp_time(vk, v_out, cfg.max_accel)
            plan.const_distance(vk, 0.5 * cfg.pass_length + d_back - d2 - d_out)
            plan.ramp(vk, v_out, cfg.max_accel)
        else:
            d_in = plan.ramp(v_in, vk, cfg.max_accel)
            d_out = 0.5 * (vk + v_out) * plan.ramp_time(vk, v_out, cfg.max_accel)
            plan.const_distance(vk, cfg.pass_length - d_in - d_out)
            plan.ramp(vk, v_out, cfg.max_accel)
        if k < cfg.passes - 1:
            plan.const_distance(v_turn, turn_length)
    plan.add(cfg.end_stationary_time, 0.0, 0.0)
    return plan


# --------------------------------------------------------------------------- run
def field_run(cfg: FieldConfig, imu_lever, antenna_lever, t_end: float | None = None) -> FieldRun:
    """Generate the scripted run on the fine grid cfg.dt."""
    kmax, straight = design_uturn(cfg.swath_width, cfg.turn_ramp_length, cfg.turn_min_straight)
    geo = _Geometry(cfg, kmax, straight)
    v_turn = float(np.clip(cfg.turn_yaw_rate / kmax, 0.3, max(cfg.pass_speeds)))
    plan = _plan_speed(cfg, v_turn, geo.turn_length)
    duration = plan.duration if t_end is None else min(plan.duration, t_end)
    n = int(round(duration / cfg.dt)) + 1
    t = np.arange(n) * cfg.dt
    v, vdot, s = plan.evaluate(t)
    kappa = geo.curvature(s)
    yaw_rate = kappa * v
    dt = np.diff(t)
    yaw = cfg.field_heading + np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    vn, ve = v * np.cos(yaw), v * np.sin(yaw)
    north = np.concatenate([[0.0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * dt)])
    east = np.concatenate([[0.0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * dt)])
    terrain = Terrain.rolling(cfg.terrain_slope_deg, cfg.terrain_seed, cfg.h0)
    # the start point A is on the ground: shift h0 so that H(0, 0) = cfg.h0
    terrain.h0 = cfg.h0 - (terrain.height(0.0, 0.0) - terrain.h0)
    truth = build_truth(t, north, east, yaw, yaw_rate, v, vdot, terrain,
                        cfg.lat0, cfg.lon0, imu_lever, antenna_lever)
    d_b = cfg.pass_length * np.array([math.cos(cfg.field_heading), math.sin(cfg.field_heading), 0.0])
    lat_b, lon_b, _ = earth.offset_geodetic(cfg.lat0, cfg.lon0, cfg.h0, d_b)
    line = FieldLine(cfg.lat0, cfg.lon0, lat_b, lon_b, cfg.field_heading % (2 * math.pi),
                     cfg.swath_width, cfg.h0)
    return FieldRun(truth=truth, line=line, passes=geo.passes, terrain=terrain, s=s,
                    turn_speed=v_turn, turn_curvature=kmax)
