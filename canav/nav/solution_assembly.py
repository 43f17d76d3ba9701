"""Assembling the NavSolution of an IMU sample from the navigator's parts.

- `aligning_solution`: before the INS runs, the aligner's roll, pitch and gyro
  bias and the 12-state filter's antenna position and velocity;
- `ins_solution`: once the INS runs, the strapdown state (position of the IMU,
  velocity, attitude, rates and acceleration in NED) and the error-state
  filter's figures (InsAiding.solution_terms);
- `repeated_solution`: the previous solution again, for a sample that could not
  be used.

The navigator decides the state and the flags (its state machine); these
functions only build the solution. Pure numerics: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav.solution import NavFlag, NavSolution, NavState, blank_solution, navflag
from canav.nav.strapdown import vec3
from canav.samples import FixMethod

_NF_REVERSE = int(NavFlag.REVERSE)
# the array fields aligning_solution sets itself, by (levelled, GNSS filter initialised):
# their defaults are not copied (~0.3 us each)
_SET_LATER = {(lev, ini): frozenset(("gyro_bias",) + (("euler_std",) if lev else ())
                                    + (("vel_ned", "pos_cov_ned", "vel_std") if ini else ()))
              for lev in (False, True) for ini in (False, True)}


def aligning_solution(t: float, state: NavState, flags: int, aligner, gnss_filter) -> NavSolution:
    """The solution before the INS runs (state WAITING, LEVELLING or HEADING_PENDING).

    Roll, pitch (with their std) and gyro bias from the aligner once levelled;
    the antenna's position, velocity and their covariance from the 12-state
    filter once it is initialised (no attitude yet for the lever arm).
    """
    al = aligner
    gf = gnss_filter
    sol = blank_solution(t, state, navflag(flags), _SET_LATER[al.levelled, gf.initialised])
    if al.levelled:
        sol.roll, sol.pitch = float(al.roll), float(al.pitch)
        sol.euler_std = vec3(al.roll_std, al.pitch_std, math.inf)
    sol.gyro_bias = np.asarray(al.gyro_bias, dtype=float).copy()
    if gf.initialised:
        sol.fading_factor = float(gf.fading_factor)
        sol.gnss_age = max(0.0, t - gf.t)
        lat, lon, h = gf.position
        sol.lat, sol.lon, sol.height = lat, lon, h
        sol.vel_ned = gf.velocity_ned
        sol.pos_cov_ned = gf.position_cov_ned
        sol.vel_std = np.sqrt(np.maximum(gf.velocity_cov.diagonal(), 0.0))   # (np.diag: ~1 us more)
    return sol


def ins_solution(t: float, state: NavState, flags: int, ins, terms: dict, w_out, f_c, direction: int,
                 reverse_speed: float, method: FixMethod | None, gnss_age: float, coast: float,
                 fading_factor: float) -> NavSolution:
    """The solution once the INS runs.

    Parameters
    ----------
    t, state, flags : the sample's time [s], the navigator's state and NavFlag bits.
    ins : Strapdown (position of the IMU, velocity, attitude).
    terms : InsAiding.solution_terms() (covariances and sensor-error estimates).
    w_out : the output body rate [rad/s] (filtered, canav.nav.rate_estimator).
    f_c : the corrected specific force [m/s^2].
    direction : the speed sensor's direction (+1/-1) while it is recent, else 0:
        REVERSE from it, else from the INS forward speed below -reverse_speed.
    method : the fix method of the last fix used (DEAD_RECKONING set by the caller).
    gnss_age, coast : s since the last fix used; s coasting (0 while navigating).
    fading_factor : the 12-state filter's last fading factor (eq. 33).
    """
    cr = ins.dcm_rows()
    r, p, y = ins.euler_from_rows(cr)
    if direction:
        if direction < 0:
            flags |= _NF_REVERSE
    elif ins.forward_speed(cr) < -reverse_speed:
        flags |= _NF_REVERSE
    rates = ins.rate_nb(w_out, cr)
    acc = ins.accel_ned(f_c, cr)
    vel = vec3(ins.vn, ins.ve, ins.vd)
    ch = terms
    return NavSolution(t, state, navflag(flags), ins.lat, ins.lon, ins.h, vel, r, p, y, rates, acc,
                       ch["pos_cov"], ch["vel_std"], ch["att_cov"], ch["euler_std"], ch["pos_att"],
                       ch["gyro_bias"], ch["accel_bias"], gnss_age, method, coast, fading_factor)


def repeated_solution(last: NavSolution | None, t_last: float | None, state: NavState, flag: int) -> NavSolution:
    """The previous solution again with `flag` added (or an empty one at t_last)."""
    if last is None:
        return NavSolution(t=t_last if t_last is not None else 0.0, state=state, flags=NavFlag(flag))
    sol = NavSolution(**{k: getattr(last, k) for k in last.__slots__})
    sol.flags = NavFlag(int(last.flags) | flag)
    return sol
