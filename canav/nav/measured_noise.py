"""The process noise from the IMU's own data (the navigator's wiring of
canav.nav.noise_estimate).

While the GNSS speed says the vehicle stands, StationaryNoiseMeter measures the
IMU's per-axis noise, vibration included; VibrationLevel compares the
high-frequency level in motion with the one at rest. Every `interval` s the
white-noise densities of the INS filter's process noise become the larger of
the measured filter density (block means over 0.5 and 1 s: vibration far
above the filter's bandwidth averages out, aliased near-DC vibration counts),
scaled by the square root of the vibration ratio, and the configured imu.*
value (a floor), per sensor the largest axis (the filter's model is
isotropic), capped at noise_*_max (docs/derivations/noise-latency-mount.md,
"Noise from the data"). While driving, ProcessNoiseScaler scales that power
up when the GNSS position innovations are correlated from one fix to the next
(too little gain), and back down to it when they are white (cfg.q_adapt); while
the INS coasts, CoastNoiseScaler scales it by what the fixes that ended the
earlier coasts showed (cfg.coast_adapt). While a vibration tone the IMU has shown
is not subtracted (canav.nav.vibration_tone), its power is added (set_tone).
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav.adaptive_noise import CoastNoiseScaler, ProcessNoiseScaler
from canav.nav.noise_estimate import StationaryNoiseMeter, VibrationLevel


class MeasuredImuNoise:
    """The process noise in use: `gyro_noise` [rad/s/sqrt(Hz)], `accel_noise` [m/s^2/sqrt(Hz)].

    Parameters
    ----------
    cfg : NavConfig (noise_from_data, imu.gyro_noise / accel_noise floors,
        noise_gyro_max / noise_accel_max ceilings).
    interval : s between two applications to the filter.
    """

    def __init__(self, cfg, interval: float = 5.0):
        self.cfg = cfg
        self.interval = interval
        on = bool(cfg.noise_from_data)
        self.meter = StationaryNoiseMeter() if on else None
        self.vibration = VibrationLevel() if on else None
        self.gyro_noise = cfg.imu.gyro_noise
        self.accel_noise = cfg.imu.accel_noise
        self._next_t = -math.inf
        self.in_motion = ProcessNoiseScaler(cfg.adaptive_window, cfg.q_adapt_max_scale, cfg.q_adapt_rho_high,
                                            cfg.q_adapt_rho_low, cfg.q_adapt_step) if cfg.q_adapt else None
        self._floor = (self.gyro_noise, self.accel_noise)   # measured at rest, or configured
        self.coast = CoastNoiseScaler(max_scale=cfg.coast_adapt_max_scale) if cfg.coast_adapt else None
        self.coasting = False
        self._tone = (0.0, 0.0)      # the loose tone's density^2 (gyro, accel)

    def add(self, t: float, dt: float | None, gyro: tuple, accel: tuple) -> None:
        """One usable, undegraded IMU sample in vehicle axes."""
        if self.meter is None:
            return
        self.meter.add(t, gyro, accel)
        if dt is not None:
            self.vibration.add(t, dt, gyro, accel, self.meter.moving(t))

    def speed_hint(self, t: float, speed: float) -> None:
        if self.meter is not None:
            self.meter.speed_hint(t, speed)

    def innovation(self, t: float, z, s_diag) -> None:
        """An accepted GNSS position innovation z, diag S (its whiteness: ProcessNoiseScaler)."""
        if self.in_motion is not None:
            self.in_motion.add(t, z, s_diag)

    @property
    def scale(self) -> float:
        """The scale of the IMU's white-noise power in use (1: none): in motion, times
        the coasting scale while coasting."""
        s = self.in_motion.scale if self.in_motion is not None else 1.0
        if self.coasting:
            s *= self.coast.scale
        return s

    def set_coasting(self, kf, coasting: bool) -> None:
        """Whether the INS coasts now (no fix taken for coast_adapt_after s): the
        filter's densities follow at once."""
        coasting = bool(coasting) and self.coast is not None
        if coasting != self.coasting:
            self.coasting = coasting
            self._set(kf)

    def set_tone(self, kf, power: tuple, bandwidth: float) -> None:
        """The power of a vibration tone the IMU has shown but that is not
        subtracted now (canav.nav.vibration_tone), spread over `bandwidth` Hz
        (two-sided): added to the white-noise densities (capped as the measured
        ones) while it lasts."""
        tone = (power[0] / bandwidth, power[1] / bandwidth)
        if tone != self._tone:
            self._tone = tone
            if kf is not None:
                self._set(kf)

    def gap_end(self, z_h2: float, hph_h: float, r_h: float) -> None:
        """The fix that ended a coast of at least coast_adapt_learn s (CoastNoiseScaler.gap_end)."""
        if self.coast is not None:
            self.coast.gap_end(z_h2, hph_h, r_h)

    def restart(self) -> None:
        """A new INS filter: the measured values are applied at once, the in-motion
        scale starts again from 1."""
        self._next_t = -math.inf
        # the new filter has the configured densities: the next apply sets them
        self.gyro_noise, self.accel_noise = self.cfg.imu.gyro_noise, self.cfg.imu.accel_noise
        if self.in_motion is not None:
            self.in_motion.reset()
        self.coasting = False

    def due(self, t: float) -> bool:
        return t >= self._next_t

    def apply(self, t: float, kf, detectors=()) -> None:
        """Set the filter's white-noise densities from the measurements (when
        changed; kf None before the INS runs), and the stationary detectors'
        thresholds from the std at rest (StationaryDetector.follow_noise): the
        aligner's too, so that an idling, vibrating IMU is levelled at rest and
        not in motion from the GNSS acceleration."""
        c = self.cfg
        self._next_t = t + self.interval
        if kf is not None and self.in_motion is not None:
            self.in_motion.step()
        r = self.meter.result() if self.meter is not None else None
        if r is not None:
            for detector in detectors:
                detector.follow_noise(r.gyro_std, r.accel_std, r.gyro_filter_density, r.accel_filter_density)
        if kf is None:
            return
        if r is None:
            self._set(kf)
            return
        g = float(np.max(r.gyro_filter_density))
        a = float(np.max(r.accel_filter_density))
        ratio = self.vibration.ratio()
        if ratio is not None:
            # the vibration's power grows with the engine's load: so does its
            # low-frequency part measured at rest
            g *= math.sqrt(max(1.0, ratio[0]))
            a *= math.sqrt(max(1.0, ratio[1]))
        g = min(c.noise_gyro_max, max(c.imu.gyro_noise, g))
        a = min(c.noise_accel_max, max(c.imu.accel_noise, a))
        self._floor = (g, a)
        self._set(kf)

    def _set(self, kf) -> None:
        """The filter's densities: the floor (at rest, or configured) times the
        square root of the in-motion power scale, plus the loose tone's power
        (set_tone; not beyond the ceilings), when changed."""
        k = math.sqrt(self.scale)
        g, a = self._floor[0] * k, self._floor[1] * k
        if self._tone[0] or self._tone[1]:
            c = self.cfg
            g = min(max(g, c.noise_gyro_max), math.sqrt(g * g + self._tone[0]))
            a = min(max(a, c.noise_accel_max), math.sqrt(a * a + self._tone[1]))
        if g != self.gyro_noise or a != self.accel_noise:
            self.gyro_noise, self.accel_noise = g, a
            kf.set_imu_noise(g, a)
