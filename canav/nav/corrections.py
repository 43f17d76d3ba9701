"""The running sensor corrections of the closed loop.

The INS filter estimates the residual errors of the *corrected* sensor outputs
(canav.nav.ins_filter); every estimate is added to these corrections
(`apply`) and the error state is reset. The corrected outputs
(docs/derivations/ins-filter.md, "State"):

    w_c = (w_meas - b_g - b_m) / (1 + s_g)   minus (m_x, m_y, 0) w_c,z
    f_c = f_meas - b_a
    v_c = v_wheel / (1 + k_odo)

Plain Python floats: these run at the IMU rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from canav.nav.state import NAV_FIRST, NAV_LAST, X, Y, Z, StateLayout, ins_layout

# the navigation blocks of the error state (fed back into the mechanisation, not here)
_L_ALL = ins_layout()
_NAV_BLOCKS = {n for n, _ in _L_ALL.blocks[_L_ALL.names().index(NAV_FIRST):_L_ALL.names().index(NAV_LAST) + 1]}
# blocks whose feedback is not an addition (canav.nav.aiding.InsAiding.feedback): the
# GNSS latency (clamped) and the mount residual (rotates the input rotation)
_FED_BY_AIDING = {"latency", "mount"}


def _zeros3() -> list[float]:
    return [0.0, 0.0, 0.0]


@dataclass
class SensorCorrections:
    """Estimated sensor errors subtracted from the raw outputs.

    Attributes
    ----------
    gyro_bias : gyro constant drift b_g [rad/s], body x, y, z.
    gyro_markov : gyro first-order Gauss-Markov part b_m [rad/s].
    accel_bias : accelerometer bias b_a [m/s^2].
    gyro_scale : gyro scale-factor errors s_g [-].
    gyro_misalignment : (m_x, m_y), the yaw rate seen by the x and y gyros [-].
    odo_scale : wheel/radar speed scale-factor error k [-].
    gnss_bias : time-correlated GNSS position error b_r, NED [m] (not a sensor
        correction of the IMU: subtracted from the fixes).
    """

    gyro_bias: list = field(default_factory=_zeros3)
    gyro_markov: list = field(default_factory=_zeros3)
    accel_bias: list = field(default_factory=_zeros3)
    gyro_scale: list = field(default_factory=_zeros3)
    gyro_misalignment: list = field(default_factory=lambda: [0.0, 0.0])
    odo_scale: float = 0.0
    gnss_bias: list = field(default_factory=_zeros3)

    @classmethod
    def from_gyro_bias(cls, gyro_bias) -> "SensorCorrections":
        """Start values: the aligner's gyro bias, everything else zero."""
        return cls(gyro_bias=[float(x) for x in gyro_bias])

    def copy(self) -> "SensorCorrections":
        return SensorCorrections(list(self.gyro_bias), list(self.gyro_markov), list(self.accel_bias),
                                 list(self.gyro_scale), list(self.gyro_misalignment), self.odo_scale,
                                 list(self.gnss_bias))

    # ------------------------------------------------------------ sensor outputs
    def correct_gyro(self, gx: float, gy: float, gz: float) -> tuple[float, float, float]:
        """Corrected rate: (w_meas - bias) / (1 + s), minus the yaw rate's misalignment share."""
        bg, bm, sg, mg = self.gyro_bias, self.gyro_markov, self.gyro_scale, self.gyro_misalignment
        wz = (gz - bg[Z] - bm[Z]) / (1.0 + sg[Z])
        return ((gx - bg[X] - bm[X]) / (1.0 + sg[X]) - mg[X] * wz,
                (gy - bg[Y] - bm[Y]) / (1.0 + sg[Y]) - mg[Y] * wz,
                wz)

    def correct_accel(self, ax: float, ay: float, az: float) -> tuple[float, float, float]:
        """Corrected specific force f_meas - b_a."""
        ba = self.accel_bias
        return (ax - ba[X], ay - ba[Y], az - ba[Z])

    @property
    def total_gyro_bias(self) -> list[float]:
        """b_g + b_m."""
        return [self.gyro_bias[i] + self.gyro_markov[i] for i in range(3)]

    # ------------------------------------------------------------ time
    def decay_markov(self, dt: float, tau: float) -> None:
        """The Gauss-Markov part decays with its correlation time over dt."""
        e = math.exp(-dt / tau)
        bm = self.gyro_markov
        bm[X] *= e
        bm[Y] *= e
        bm[Z] *= e

    def rotate_body(self, r) -> None:
        """The body axes turned by R (r, 3x3, the mount feedback): the body-frame
        biases turn with them (b <- R b)."""
        r = r.tolist() if hasattr(r, "tolist") else r     # Python floats: the same products, no numpy scalars
        for name in ("gyro_bias", "gyro_markov", "accel_bias"):
            b = getattr(self, name)
            setattr(self, name, [float(r[i][X] * b[X] + r[i][Y] * b[Y] + r[i][Z] * b[Z]) for i in (X, Y, Z)])

    def decay_gnss_bias(self, dt: float, tau: float) -> None:
        e = math.exp(-dt / tau)
        b = self.gnss_bias
        b[X] *= e
        b[Y] *= e
        b[Z] *= e

    # ------------------------------------------------------------ closed loop
    def apply(self, dx: list, L: StateLayout) -> None:
        """Add the filter's sensor-error estimates (dx as a list of floats, laid
        out by L) to the corrections: every block of L beyond the navigation
        states goes to the field of the same name (a list, or a float for a
        one-state block); a new sensor state is a field here with its block's name."""
        for name, start, stop in _fed_blocks(L):
            corr = getattr(self, name)
            if isinstance(corr, list):
                for k, i in enumerate(range(start, stop)):
                    corr[k] += dx[i]
            else:
                setattr(self, name, corr + dx[start])


_FED_CACHE: list = [None, ()]


def _fed_blocks(L: StateLayout) -> tuple:
    """(name, start, stop) of the blocks of L that `apply` adds to the corrections
    (cached for the last layout: it runs at every feedback)."""
    if _FED_CACHE[0] is not L:
        _FED_CACHE[1] = tuple((name, L.block(name).start, L.block(name).stop) for name, _ in L.blocks
                              if name not in _NAV_BLOCKS and name not in _FED_BY_AIDING)
        _FED_CACHE[0] = L
    return _FED_CACHE[1]
