"""Innovation gating of GNSS fixes and the shift detector.

A single fix that fails its gate is an outlier (rejected, GNSS_OUTLIER); a
persistent shift (e.g. float -> fixed, a new base station) makes every fix
fail. `ShiftDetector` tells them apart: after `count` consecutive rejections
spanning at least `time` seconds the shift is accepted (the caller opens its
covariance to it, or re-initialises). The same rule serves the INS filter's
position gate and the prediction gate of the 12-state filter
(`prediction_gate`, before the INS runs and while the IMU is silent).
The INS filter's position gate judges its consecutive rejections by their
innovations instead (canav.nav.innovation_monitor): `reacquire_covariance`
opens the navigation covariance to a consistent run, `fix_agrees` tells a
wrong INS from fixes that jumped (docs/derivations/innovation-monitor.md).
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav import earth
from canav.nav.state import GNSS, D, E, N
from canav.samples import FixMethod, GnssFix


def usable_fix(f: GnssFix) -> GnssFix | None:
    """The fix with a finite time and position (a non-finite height dropped:
    horizontal only), or None for an unusable fix or one without a position
    solution (NO_FIX, DEAD_RECKONING)."""
    try:
        lat, lon = float(f.lat), float(f.lon)
        tm = float(f.t_meas if f.t_meas is not None else f.t)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(tm)) or abs(lat) > math.pi / 2:
        return None
    if f.height is not None and not math.isfinite(float(f.height)):
        f = GnssFix(t=f.t, lat=lat, lon=lon, height=None, method=f.method, num_sats=f.num_sats,
                    hdop=f.hdop, source=f.source, t_meas=tm)
    if f.method in (FixMethod.NO_FIX, FixMethod.DEAD_RECKONING):
        return None
    return f


class ShiftDetector:
    """Consecutive rejected fixes: an outlier or a shift.

    Parameters
    ----------
    count : rejections before a shift is accepted (NavConfig.shift_accept_count).
    time : s, over at least this time (NavConfig.shift_accept_time).
    """

    def __init__(self, count: int, time: float):
        self.count_limit = count
        self.time_limit = time
        self.count = 0
        self.first_t = math.nan

    def accepted(self) -> None:
        """A fix passed its gate: the run of rejections ends."""
        self.count = 0

    def rejected(self, t: float) -> bool:
        """A fix at t failed its gate. Returns True when the rejections are a
        shift to accept (the run is not ended here: see `accepted`)."""
        if self.count == 0:
            self.first_t = t
        self.count += 1
        return self.count >= self.count_limit and t - self.first_t >= self.time_limit - 1e-9

    def shift_time(self, dt: float) -> None:
        """The receive clock was re-based by dt."""
        self.first_t += dt


def prediction_gate(gf, fix: GnssFix, sigma_h: float) -> bool:
    """Whether a fix agrees with the 12-state filter's prediction to its time.

    Horizontal distance <= 0.5 m + 5 sigma + 2 m/s^2 dt^2, sigma from the
    predicted position variance (position and velocity parts) and the fix's
    own sigma_h. True while the filter has fewer than 3 updates or the fix is
    not after it.
    """
    tm = float(fix.t_meas)
    if not gf.initialised or gf.n_updates < 3 or not (tm > gf.t):
        return True
    pred = gf.predicted(tm)
    lat, lon, h = float(pred[GNSS.comp("pos", N)]), float(pred[GNSS.comp("pos", E)]), float(pred[GNSS.comp("pos", D)])
    h_f = float(fix.height) if fix.height is not None else h
    d = earth.geodetic_difference_ned(fix.lat, fix.lon, h_f, lat, lon, h)
    P = gf.P
    dt = tm - gf.t
    pN, pE = GNSS.comp("pos", N), GNSS.comp("pos", E)
    vN, vE = GNSS.comp("vel", N), GNSS.comp("vel", E)
    var = float(P[pN, pN] + P[pE, pE] + (P[vN, vN] + P[vE, vE]) * dt * dt) + 2.0 * sigma_h * sigma_h
    lim = 0.5 + 5.0 * math.sqrt(max(var, 0.0)) + 2.0 * dt * dt
    return math.hypot(d[N], d[E]) <= lim


def fix_agrees(gf, fix: GnssFix, sigma_h: float) -> bool:
    """Whether a fix lies where the 12-state filter (which follows the fixes
    alone) predicts it: horizontal distance <= 3 sigma + 5 cm, sigma as in
    `prediction_gate`. False while the filter has fewer than 10 updates or the
    fix is before it. A consistent run of rejected fixes that the 12-state
    filter agrees with means the INS is wrong; one it disagrees with, that the
    fixes jumped (docs/derivations/innovation-monitor.md, "Reacquisition")."""
    tm = float(fix.t_meas)
    if not gf.initialised or gf.n_updates < 10 or not (tm >= gf.t):
        return False
    pred = gf.predicted(tm)
    lat, lon, h = float(pred[GNSS.comp("pos", N)]), float(pred[GNSS.comp("pos", E)]), float(pred[GNSS.comp("pos", D)])
    d = earth.geodetic_difference_ned(fix.lat, fix.lon, h, lat, lon, h)
    P = gf.P
    dt = tm - gf.t
    pN, pE = GNSS.comp("pos", N), GNSS.comp("pos", E)
    vN, vE = GNSS.comp("vel", N), GNSS.comp("vel", E)
    var = float(P[pN, pN] + P[pE, pE] + (P[vN, vN] + P[vE, vE]) * dt * dt) + 2.0 * sigma_h * sigma_h
    return math.hypot(d[N], d[E]) <= 3.0 * math.sqrt(max(var, 0.0)) + 0.05


def reacquire_covariance(P, layout, verdict, sigma_h: float, sigma_v: float, vel_ned, yaw: float,
                         vel_floor: float, heading_floor: float) -> None:
    """Open the navigation covariance P (in place) to a consistent run of
    rejected fixes (canav.nav.innovation_monitor.Verdict, innovations in NED):
    position by the fitted offset now (plus the fix noise), velocity by its
    drift (plus vel_floor), heading by the angle between the INS yaw and the
    course the fixes show (the INS velocity less the drift; folded to 90 deg,
    either way of travel; plus heading_floor). docs/derivations/innovation-monitor.md,
    "Reacquisition"."""
    off, rate = verdict.offset, verdict.rate
    drift2 = float(np.dot(rate, rate))
    for i in range(off.size):
        p = layout.comp("pos", i)
        P[p, p] += float(off[i]) ** 2 + (sigma_h if i < 2 else sigma_v) ** 2
    for i in range(3):
        v = layout.comp("vel", i)
        P[v, v] += drift2 + vel_floor ** 2
    d_psi = heading_gap(vel_ned, rate, yaw)
    k = layout.comp("att", D)                     # phi_D: the heading's error
    P[k, k] += d_psi ** 2 + heading_floor ** 2


def heading_gap(vel_ned, drift, yaw: float, min_speed: float = 0.5) -> float:
    """|yaw - course| [rad] of the velocity the fixes show, folded into [0, pi/2]
    (forward or reverse); 0 below min_speed. The innovations are INS minus fix,
    so their drift is the INS velocity's error and the fixes' velocity is the INS
    velocity less the drift (NED). A heading error turns the course through the
    non-holonomic constraint, a velocity error alone does not: the witness is
    the INS's own yaw, not the direction of its (possibly wrong) velocity."""
    vn = float(vel_ned[N]) - float(drift[N])
    ve = float(vel_ned[E]) - float(drift[E])
    if math.hypot(vn, ve) < min_speed:
        return 0.0
    return abs(math.remainder(float(yaw) - math.atan2(ve, vn), math.pi))    # in [0, pi/2]
