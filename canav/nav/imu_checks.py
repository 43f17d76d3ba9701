"""IMU sample checks and held values.

`ImuSampleCheck` classifies every raw sample before the navigator uses it:
the sensor's own flags, frozen outputs (identical consecutive raw values: a
real sensor's noise never repeats exactly), physically impossible values
(beyond any MEMS range) and single-sample spikes (canav.nav.imu_spike: a jump
no vehicle makes, bridged like a missing half; a sensor that keeps making them
is faulty). `HeldValues` accounts for the samples that were
replaced by the last good ones (docs/derivations/ins-filter.md, "Degraded
input").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from canav.nav.imu_spike import SpikeConfig, SpikeDetector
from canav.nav.solution import NavFlag
from canav.samples import ImuFlag, ImuSample

STUCK_COUNT = 5          # identical consecutive raw samples -> STUCK
GYRO_MAX = 30.0          # rad/s, sum of |components| beyond which a gyro sample is impossible
ACCEL_MAX = 300.0        # m/s^2

_NF_IMU_DEGRADED = int(NavFlag.IMU_DEGRADED)
_NF_IMU_FAULT = int(NavFlag.IMU_FAULT)
_IF_ACCEL_DEGRADED = int(ImuFlag.ACCEL_DEGRADED)
_IF_ACCEL_ERROR = int(ImuFlag.ACCEL_ERROR)
_IF_ACCEL_MISSING = int(ImuFlag.ACCEL_MISSING)
_IF_GYRO_DEGRADED = int(ImuFlag.GYRO_DEGRADED)
_IF_GYRO_ERROR = int(ImuFlag.GYRO_ERROR)
_IF_GYRO_MISSING = int(ImuFlag.GYRO_MISSING)
_IF_SATURATED = int(ImuFlag.SATURATED)
_IF_STUCK = int(ImuFlag.STUCK)
_DEGRADED = _IF_GYRO_DEGRADED | _IF_ACCEL_DEGRADED
# the masks of check(), formed once
_GYRO_BAD = _IF_GYRO_ERROR | _IF_GYRO_MISSING
_ACCEL_BAD = _IF_ACCEL_ERROR | _IF_ACCEL_MISSING
_MISSING = _IF_GYRO_MISSING | _IF_ACCEL_MISSING
_FAULT = _IF_SATURATED | _IF_STUCK | _IF_GYRO_ERROR | _IF_ACCEL_ERROR


@dataclass(slots=True)
class CheckedSample:
    """A raw sample as Python floats with its verdict."""

    gyro: tuple          # (gx, gy, gz) raw [rad/s] (NaN when unreadable)
    accel: tuple         # (ax, ay, az) raw [m/s^2]
    imu_flags: int       # the sensor's ImuFlag plus STUCK / ERROR found here
    nav_flags: int       # NavFlag bits for the solution (IMU_FAULT, IMU_DEGRADED)
    gyro_ok: bool        # the gyro half can be used
    accel_ok: bool
    usable: bool         # both halves usable and not saturated
    spike: bool = False  # a half was a spike (not usable, IMU_DEGRADED)

    @property
    def gyro_held(self) -> bool:
        """The gyro half is replaced by the last good value."""
        return not (self.gyro_ok and not (self.imu_flags & _IF_SATURATED))

    @property
    def accel_held(self) -> bool:
        return not (self.accel_ok and not (self.imu_flags & _IF_SATURATED))


def gyro_plausible(w) -> bool:
    """Finite and inside the physical range."""
    return all(math.isfinite(x) for x in w) and abs(w[0]) + abs(w[1]) + abs(w[2]) < GYRO_MAX


class ImuSampleCheck:
    """Flags, frozen outputs and range of each raw sample, in time order."""

    def __init__(self, spikes: SpikeConfig | None = None) -> None:
        self.spikes = SpikeDetector(spikes)
        self._last_g: tuple | None = None
        self._last_a: tuple | None = None
        self._stuck_g = 0
        self._stuck_a = 0

    def check(self, s: ImuSample, dt: float | None = None) -> CheckedSample:
        """The verdict on sample s, dt after the previous one (without dt no
        spike test: the vehicle's largest change needs the interval)."""
        try:
            sf = int(s.flags)
        except (TypeError, ValueError):
            sf = _IF_GYRO_ERROR | _IF_ACCEL_ERROR
        g = s.gyro
        a = s.accel
        try:
            gx, gy, gz = float(g[0]), float(g[1]), float(g[2])
            ax, ay, az = float(a[0]), float(a[1]), float(a[2])
        except (TypeError, IndexError, ValueError):
            gx = gy = gz = ax = ay = az = math.nan
            sf |= _IF_GYRO_ERROR | _IF_ACCEL_ERROR
        # frozen values (a real sensor's noise never repeats exactly)
        rg, ra = (gx, gy, gz), (ax, ay, az)
        self._stuck_g = self._stuck_g + 1 if rg == self._last_g else 0
        self._stuck_a = self._stuck_a + 1 if ra == self._last_a else 0
        self._last_g, self._last_a = rg, ra
        stuck_g = self._stuck_g >= STUCK_COUNT
        stuck_a = self._stuck_a >= STUCK_COUNT
        if stuck_g or stuck_a:
            sf |= _IF_STUCK
        # physically impossible values (beyond any MEMS range) are errors, not data
        gyro_ok = (not (sf & _GYRO_BAD) and not stuck_g
                   and abs(gx) + abs(gy) + abs(gz) < GYRO_MAX)
        accel_ok = (not (sf & _ACCEL_BAD) and not stuck_a
                    and abs(ax) + abs(ay) + abs(az) < ACCEL_MAX)
        if not (gyro_ok and accel_ok) and not (sf & _MISSING):
            sf |= _IF_GYRO_ERROR if not gyro_ok else 0
            sf |= _IF_ACCEL_ERROR if not accel_ok else 0
        nf = 0
        if sf & _FAULT:
            nf |= _NF_IMU_FAULT
        if sf & _DEGRADED or not (gyro_ok and accel_ok):
            nf |= _NF_IMU_DEGRADED
        # a spike (a jump no vehicle makes) is bridged like a missing half
        t = float(s.t)
        spike_g = spike_a = False
        if dt is not None and dt > 0.0:
            spike_g, spike_a = self.spikes.check(t, dt, rg, ra, gyro_ok, accel_ok)
        spike = spike_g or spike_a
        if spike:
            nf |= _NF_IMU_DEGRADED
            gyro_ok = gyro_ok and not spike_g
            accel_ok = accel_ok and not spike_a
        if self.spikes.faulty(t):
            nf |= _NF_IMU_FAULT          # a sensor that keeps spiking
        usable = gyro_ok and accel_ok and not (sf & _IF_SATURATED)
        return CheckedSample(rg, ra, sf, nf, gyro_ok, accel_ok, usable, spike)


def held_outputs(chk: CheckedSample, last_good, corrections, ins) -> tuple[tuple, tuple]:
    """Corrected (w, f) for an unusable sample: a held half takes the last good
    corrected value (without one: zero rate and the specific force of the
    current attitude at rest), a usable half its own corrected value."""
    if last_good is None:
        w = (0.0, 0.0, 0.0)
        gv = ins.gravity
        r, p, _ = ins.euler()
        f = (gv * math.sin(p), -gv * math.sin(r) * math.cos(p), -gv * math.cos(r) * math.cos(p))
    else:
        w, f = last_good
    if not chk.gyro_held:
        w = corrections.correct_gyro(*chk.gyro)
    if not chk.accel_held:
        f = corrections.correct_accel(*chk.accel)
    return w, f


class HeldValues:
    """Variance added by held samples over a covariance interval.

    With the held time of a sensor half running from T0 to T1 = T0 + dt, one
    held sample adds q_rw^2 (T1^3 - T0^3) / 3 + q_white^2 dt (the error of a
    held value grows like a random walk of the rate or acceleration); the gyro
    half's goes to the attitude, the accelerometer half's to the velocity.
    A usable half ends its run.
    """

    def __init__(self) -> None:
        self.var_att = 0.0       # attitude variance of this interval's held gyro values
        self.var_vel = 0.0       # velocity variance of the held accelerometer values
        self.bad_dt = 0.0        # unusable dt in the current covariance interval
        self._run_g = 0.0        # s the gyro output has been held (consecutive)
        self._run_a = 0.0

    def good(self) -> None:
        """A usable sample: both runs end."""
        self._run_g = self._run_a = 0.0

    def held(self, dt: float, gyro_held: bool, accel_held: bool, cfg) -> None:
        """An unusable sample of dt; cfg: NavConfig (held_rate_rw, held_rate_white,
        held_accel_rw, held_accel_white)."""
        self.bad_dt += dt
        if gyro_held:
            t0 = self._run_g
            t1 = self._run_g = t0 + dt
            q_rw, q_white = cfg.held_rate_rw, cfg.held_rate_white
            self.var_att += q_rw * q_rw * (t1 ** 3 - t0 ** 3) / 3.0 + q_white * q_white * dt
        else:
            self._run_g = 0.0
        if accel_held:
            t0 = self._run_a
            t1 = self._run_a = t0 + dt
            q_rw, q_white = cfg.held_accel_rw, cfg.held_accel_white
            self.var_vel += q_rw * q_rw * (t1 ** 3 - t0 ** 3) / 3.0 + q_white * q_white * dt
        else:
            self._run_a = 0.0

    def take(self) -> tuple[float, float] | None:
        """(attitude, velocity) variance of the interval and a new interval; None
        when the interval held nothing."""
        if self.bad_dt <= 0.0:
            return None
        out = (self.var_att, self.var_vel)
        self.clear()
        return out

    def clear(self) -> None:
        self.var_att = self.var_vel = 0.0
        self.bad_dt = 0.0
