"""The navigation solution: what the navigator returns after every IMU sample.

Conventions (docs/conventions.md): position of the IMU (the INS reference
point) as geodetic lat/lon [rad] and ellipsoidal height [m]; velocity in NED
[m/s]; attitude as ZYX Euler angles roll, pitch, yaw [rad] of the body frame
FRD with respect to NED; body rates are bias-corrected w_nb^b ~ w_ib^b [rad/s].
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

import numpy as np

from canav.samples import FixMethod


class NavState(IntEnum):
    WAITING = 0          # no usable IMU data yet
    LEVELLING = 1        # collecting samples for roll, pitch and gyro bias
    HEADING_PENDING = 2  # levelled; waiting for speed to get heading from GNSS
    NAVIGATING = 3       # full solution with GNSS aiding
    COASTING = 4         # full solution, GNSS lost, within the coasting limit
    INVALID = 5          # coasting limit exceeded, sensor silence or a fault


class NavFlag(IntFlag):
    NONE = 0
    GNSS_LOST = 1 << 0          # no GNSS fix used for longer than the gap limit
    COAST_LIMIT = 1 << 1        # coasting for longer than the configured limit
    IMU_DEGRADED = 1 << 2       # figure of merit degraded, half epoch missing
    IMU_FAULT = 1 << 3          # IMU error, saturation, stuck values
    TIME_JUMP = 1 << 4          # a receive timestamp jumped; filter was reset
    GNSS_OUTLIER = 1 << 5       # last fix rejected by the innovation gate
    REVERSE = 1 << 6            # driving backwards
    STATIONARY = 1 << 7         # zero-velocity updates active
    IMU_SILENT = 1 << 8         # IMU frames stopped (set by the service)
    FILTER_RESET = 1 << 9       # covariance repaired or filter re-initialised


@dataclass(slots=True)
class NavSolution:
    t: float
    state: NavState
    flags: NavFlag = NavFlag.NONE
    lat: float = float("nan")
    lon: float = float("nan")
    height: float = float("nan")
    vel_ned: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    roll: float = float("nan")
    pitch: float = float("nan")
    yaw: float = float("nan")         # heading, [0, 2 pi)
    rates: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    accel: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    # 1-sigma figures
    pos_cov_ned: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    vel_std: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    att_cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    euler_std: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # roll, pitch, yaw
    pos_att_cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))  # E[dr phi^T]
    # sensor error estimates (for reporting and evaluation)
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    # GNSS bookkeeping
    gnss_age: float = float("inf")    # s since the last fix the filter used
    fix_method: FixMethod | None = None
    coast_time: float = 0.0           # s without GNSS while navigating
    fading_factor: float = 1.0        # eq. 33, last value of the 12-state filter

    @property
    def valid(self) -> bool:
        return self.state in (NavState.NAVIGATING, NavState.COASTING)

    @property
    def speed(self) -> float:
        return float(np.hypot(self.vel_ned[0], self.vel_ned[1]))


# ---------------------------------------------------------------------------
# Building solutions on the per-sample path

# NavFlag(v), one shared object per value (IntFlag construction costs ~1 us per
# solution; flags are immutable)
navflag = functools.cache(NavFlag)


# The navigator builds NavSolution positionally (keyword arguments cost ~2.5 us
# more): it relies on this field order
SOLUTION_FIELDS = ("t", "state", "flags", "lat", "lon", "height", "vel_ned", "roll", "pitch", "yaw", "rates",
                   "accel", "pos_cov_ned", "vel_std", "att_cov", "euler_std", "pos_att_cov", "gyro_bias",
                   "accel_bias", "gnss_age", "fix_method", "coast_time", "fading_factor")
if tuple(f.name for f in dataclasses.fields(NavSolution)) != SOLUTION_FIELDS:
    raise ImportError("NavSolution's fields changed: update SOLUTION_FIELDS and Navigator._solution")
# a solution with NavSolution's own defaults, built from copies of one default
# instance (its default factories cost ~15 us per solution)
_SOL_DEFAULTS = [getattr(NavSolution(0.0, NavState.WAITING), k) for k in SOLUTION_FIELDS]
_SOL_ARRAYS = tuple(i for i, v in enumerate(_SOL_DEFAULTS) if isinstance(v, np.ndarray))


def blank_solution(t: float, state: NavState, flags: NavFlag, set_later: frozenset = frozenset()) -> NavSolution:
    """NavSolution(t, state, flags) with every other field at its default.
    set_later: names of array fields the caller sets at once (their default is
    not copied: the caller must replace them)."""
    vals = _SOL_DEFAULTS[:]
    vals[0], vals[1], vals[2] = t, state, flags
    for i in _SOL_ARRAYS:
        if SOLUTION_FIELDS[i] not in set_later:
            vals[i] = vals[i].copy()
    return NavSolution(*vals)
