"""The solution carried forward over a short IMU silence with held inputs.

After the last IMU sample the outputs keep their rate (issue 10 item 7): the
last corrected body rate and specific force are held and integrated by a
copy of the strapdown state, the position, velocity and attitude covariance
grow by the held-value model (docs/derivations/innovation-monitor.md,
section 3; docs/derivations/ins-filter.md "Degraded input"). The
navigator's own state is not changed.

Pure numerics: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav.solution import NavFlag, NavSolution, NavState, navflag
from canav.nav.strapdown import Strapdown
from canav.samples import FixMethod

_KEEP = int(NavFlag.STATIONARY | NavFlag.REVERSE | NavFlag.IMU_FAULT)
_NF_IMU_DEGRADED = int(NavFlag.IMU_DEGRADED)
_NF_GNSS_LOST = int(NavFlag.GNSS_LOST)


def held_prediction(cfg, ins: Strapdown, last: NavSolution, w_c, f_c, dt: float, t: float,
                    t_fix_used: float) -> NavSolution:
    """The solution `last` carried forward by dt s to t.

    Parameters
    ----------
    cfg : NavConfig (held_* noise densities, gnss_gap).
    ins : the navigator's strapdown state at the last sample (not changed).
    last : the last solution (valid).
    w_c, f_c : the last corrected body rate [rad/s] and specific force [m/s^2], held.
    dt : s since the last IMU sample (> 0).
    t : the time of the prediction [s].
    t_fix_used : t_meas of the last fix the INS filter used (-inf: none).

    Returns
    -------
    NavSolution flagged IMU_DEGRADED (and GNSS_LOST, coasting, past the GNSS gap).
    """
    p = Strapdown(ins.lat, ins.lon, ins.h, (ins.vn, ins.ve, ins.vd), ins.q, coning_sculling=False,
                  gap_limit=math.inf)
    p.step(w_c, f_c, dt)
    sol = NavSolution(**{k: getattr(last, k) for k in last.__slots__})
    sol.t = t
    sol.lat, sol.lon, sol.height = p.lat, p.lon, p.h
    sol.vel_ned = p.vel
    sol.roll, sol.pitch, sol.yaw = p.euler()
    # held rate / specific force: their errors grow as random walks (q T^3 / 3,
    # docs/derivations/ins-filter.md "Degraded input"), the position's by the
    # velocity error integrated (q T^5 / 20) and the heading's across the track
    qa, qw = cfg.held_accel_rw ** 2, cfg.held_rate_rw ** 2
    wa, ww = cfg.held_accel_white ** 2, cfg.held_rate_white ** 2
    var_att = qw * dt ** 3 / 3.0 + ww * dt
    var_vel = qa * dt ** 3 / 3.0 + wa * dt
    speed = math.hypot(p.vn, p.ve)
    vs = np.asarray(last.vel_std, dtype=float)
    var_pos = vs ** 2 * dt * dt + qa * dt ** 5 / 20.0 + wa * dt ** 3 / 3.0
    var_pos[:2] += speed * speed * (qw * dt ** 5 / 20.0 + ww * dt ** 3 / 3.0)
    sol.pos_cov_ned = np.asarray(last.pos_cov_ned, dtype=float) + np.diag(var_pos)
    sol.vel_std = np.sqrt(vs ** 2 + var_vel)
    sol.att_cov = np.asarray(last.att_cov, dtype=float) + np.eye(3) * var_att
    sol.euler_std = np.sqrt(np.asarray(last.euler_std, dtype=float) ** 2 + var_att)
    gnss_age = t - t_fix_used if math.isfinite(t_fix_used) else math.inf
    sol.gnss_age = max(gnss_age, 0.0)
    flags = (int(last.flags) & _KEEP) | _NF_IMU_DEGRADED
    if gnss_age > cfg.gnss_gap:
        sol.state = NavState.COASTING
        flags |= _NF_GNSS_LOST
        sol.coast_time = gnss_age
        sol.fix_method = FixMethod.DEAD_RECKONING
    sol.flags = navflag(flags)
    return sol
