"""The navigator's IMU-sample front end: raw sample -> checked, rotated,
corrected body rate and specific force.

- `checked`: the sample's verdict (canav.nav.imu_checks.ImuSampleCheck: flags,
  frozen outputs, range, spikes), turned into the vehicle axes
  (canav.nav.input_rotation), a vibration tone aliased near 0 Hz taken out
  (canav.nav.vibration_tone; counted in stats["imu_tone"]);
- `corrected`: the sensor corrections (canav.nav.corrections) applied to a usable
  sample; an unusable half holds the last good corrected value
  (canav.nav.imu_checks.held_outputs) and its variance is accounted
  (HeldValues, docs/derivations/ins-filter.md "Degraded input");
- the output body rate (canav.nav.rate_estimator.RateEstimator) and the mean
  corrected rate over a covariance interval (MeanRate, for the lever-arm terms
  of the measurements).

Pure numerics: no I/O.
"""

from __future__ import annotations

import numpy as np

from canav.nav.imu_checks import CheckedSample, HeldValues, ImuSampleCheck, held_outputs
from canav.nav.rate_estimator import MeanRate, RateEstimator
from canav.nav.vibration_tone import ToneCanceller
from canav.samples import ImuSample


class ImuFrontEnd:
    """Checks, corrections and held values of the IMU samples, in time order.

    Parameters
    ----------
    cfg : NavConfig (imu_spikes, rate_window, cov_interval).
    rotation : InputRotation (IMU axes -> vehicle axes).
    stats : the navigator's counters (imu_spikes, imu_bad, imu_tone).

    Attributes
    ----------
    w_c, f_c : the last corrected body rate [rad/s] and specific force [m/s^2].
    w_out : the last output body rate [rad/s] (RateEstimator).
    bad_time : s of consecutive unusable samples.
    held : HeldValues of the current covariance interval.
    """

    def __init__(self, cfg, rotation, stats: dict):
        self.cfg = cfg
        self.rotation = rotation
        self.stats = stats
        self.checks = ImuSampleCheck(cfg.imu_spikes)
        self.tone = ToneCanceller(cfg.vibration_tone) if cfg.vibration_tone.enabled else None
        self.held = HeldValues()
        self.last_good = None          # (w corrected, f corrected)
        self.bad_time = 0.0
        self.w_c = (0.0, 0.0, 0.0)
        self.f_c = (0.0, 0.0, 0.0)
        self.w_out = (0.0, 0.0, 0.0)
        self.rate_est = RateEstimator(cfg.rate_window)
        self.w_recent = MeanRate(cfg.cov_interval)

    def checked(self, s: ImuSample, dt: float) -> CheckedSample:
        """The verdict on s (dt after the previous sample), in the vehicle axes."""
        chk = self.checks.check(s, dt)
        if chk.spike:
            self.stats["imu_spikes"] += 1
        if not self.rotation.identity:
            chk.gyro, chk.accel = self.rotation.apply(chk.gyro), self.rotation.apply(chk.accel)
        if self.tone is not None:
            # a vibration tone aliased near 0 Hz out of the usable halves
            g, a = self.tone.apply(float(s.t), chk.gyro, chk.accel, chk.usable)
            if self.tone.subtracting:
                self.stats["imu_tone"] += 1
            if chk.gyro_ok:
                chk.gyro = g
            if chk.accel_ok:
                chk.accel = a
        return chk

    def corrected(self, chk: CheckedSample, t: float, dt: float, gap: float, corr, ins) -> tuple[tuple, tuple]:
        """(w, f) corrected by `corr` (SensorCorrections); an unusable sample's
        held halves from the last good values (the INS's sculling history is
        reset). After a gap (dt > gap) the output rate starts afresh."""
        if chk.usable:
            (gx, gy, gz), (ax, ay, az) = chk.gyro, chk.accel
            w = corr.correct_gyro(gx, gy, gz)
            f = corr.correct_accel(ax, ay, az)
            self.bad_time = 0.0
            self.held.good()
            self.last_good = (w, f)
            if dt <= gap:
                self.w_out = self.rate_est.update(t, dt, w)
            else:
                self.rate_est.reset()
                self.w_out = w
        else:
            self.stats["imu_bad"] += 1
            # hold the last good corrected values; the covariance is inflated
            w, f = held_outputs(chk, self.last_good, corr, ins)
            self.bad_time += dt
            self.held.held(dt, chk.gyro_held, chk.accel_held, self.cfg)
            ins.reset_history()
            self.rate_est.reset()
            self.w_out = w
        self.w_c, self.f_c = w, f
        self.w_recent.add(t, dt, w)
        return w, f

    def mean_rate(self) -> np.ndarray:
        """Mean corrected body rate over the last cov_interval seconds (MeanRate)."""
        return self.w_recent.mean(self.w_c)

    def turn(self, r) -> None:
        """The body axes were turned by r (the mount feedback): so turn the held values."""
        if self.last_good is not None:
            w, f = self.last_good
            self.last_good = (tuple((r @ np.array(w)).tolist()), tuple((r @ np.array(f)).tolist()))

    def restart(self, clear_held: bool = False) -> None:
        """A bridged silence or an INS restart: the rate estimates and the spike
        detector start afresh (and, for a restart, the held values are forgotten)."""
        if clear_held:
            self.held.clear()
        self.rate_est.reset()
        self.w_recent.clear()
        self.checks.spikes.reset()
