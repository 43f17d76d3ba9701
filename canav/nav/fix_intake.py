"""The navigator's GNSS-fix front end: which fixes are new, which wait for the
IMU, and the gate of the fixes only the 12-state filter sees.

- `admit`: a usable fix (canav.nav.gating.usable_fix) that is not the same fix
  again (same measurement time and position: it adds no information);
- the fixes waiting for the IMU to reach their time, in t_meas order (`queue`,
  `due`; at 100 Hz every fix waits for the next sample's settle());
- `pre_ins_update`: before the INS runs, or while the IMU is silent, a fix goes
  to the 12-state filter alone, gated against that filter's own prediction
  (canav.nav.gating.prediction_gate; a single bad fix is rejected with
  GNSS_OUTLIER, a shift re-initialises the filter on the new positions).

Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator

import numpy as np

from canav.nav.gating import ShiftDetector, prediction_gate, usable_fix
from canav.nav.solution import NavFlag
from canav.samples import GnssFix

_NF_GNSS_OUTLIER = int(NavFlag.GNSS_OUTLIER)
MAX_PENDING = 50


class FixIntake:
    """GNSS fixes on their way into the navigator.

    Parameters
    ----------
    cfg : NavConfig (gnss_sigma, shift_accept_count, shift_accept_time).
    gnss_filter : the navigator's GnssDynamicFilter (updated by `pre_ins_update`).
    stats : the navigator's counters (gnss_duplicate, gnss_rejected).

    Attributes
    ----------
    pending : deque of the fixes waiting for the IMU, in t_meas order.
    flags : NavFlag bits for the next solution (GNSS_OUTLIER); the navigator clears them.
    last_pre_ins : the last fix the 12-state filter took before the INS ran.
    """

    def __init__(self, cfg, gnss_filter, stats: dict):
        self.cfg = cfg
        self.gnss_filter = gnss_filter
        self.stats = stats
        self.pending: deque[GnssFix] = deque()
        self.flags = 0
        self.last_pre_ins: GnssFix | None = None
        self._shift = ShiftDetector(cfg.shift_accept_count, cfg.shift_accept_time)
        self._last_tm = math.nan
        self._last_ll = (math.nan, math.nan)

    def admit(self, f: GnssFix) -> GnssFix | None:
        """The fix if it is usable and new, else None (a repeat is counted)."""
        f = usable_fix(f)
        if f is None:
            return None
        lat, lon = float(f.lat), float(f.lon)
        tm = float(f.t_meas if f.t_meas is not None else f.t)
        if tm == self._last_tm and lat == self._last_ll[0] and lon == self._last_ll[1]:
            self.stats["gnss_duplicate"] += 1      # the same fix again adds no information
            return None
        self._last_tm, self._last_ll = tm, (lat, lon)
        return f

    def queue(self, f: GnssFix) -> None:
        """Into the fixes waiting for the IMU, in t_meas order (at most MAX_PENDING)."""
        p = self.pending
        p.append(f)
        if len(p) > 1 and p[-2].t_meas > f.t_meas:
            ordered = sorted(p, key=lambda x: x.t_meas)
            p.clear()
            p.extend(ordered)
        while len(p) > MAX_PENDING:
            p.popleft()

    def due(self, t: float) -> Iterator[GnssFix]:
        """The waiting fixes measured at or before t, oldest first (taken off the queue)."""
        p = self.pending
        while p and p[0].t_meas <= t + 1e-9:
            yield p.popleft()

    def clear(self) -> None:
        """Forget the waiting fixes (a clock jump, a silence, a restart)."""
        self.pending.clear()

    def pre_ins_update(self, f: GnssFix) -> bool:
        """The fix into the 12-state filter alone if it passes the prediction
        gate (or a shift is accepted); False: rejected."""
        if not self._gate(f):
            return False
        sh, sv = self.cfg.gnss_sigma(f.method, f.hdop)
        self.gnss_filter.update(f, np.array([sh, sh, sv]))
        return True

    def _gate(self, f: GnssFix) -> bool:
        sh, _ = self.cfg.gnss_sigma(f.method, f.hdop)
        if prediction_gate(self.gnss_filter, f, sh):
            self._shift.accepted()
            return True
        self.stats["gnss_rejected"] += 1
        self.flags |= _NF_GNSS_OUTLIER
        if self._shift.rejected(float(f.t_meas)):
            self._shift.accepted()
            self.gnss_filter.reset()
            return True
        return False
