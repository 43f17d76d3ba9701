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
"Noise from the data").
"""

from __future__ import annotations

import math

import numpy as np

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

    def restart(self) -> None:
        """A new INS filter: the measured values are applied at once."""
        self._next_t = -math.inf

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
        if self.meter is None:
            return
        r = self.meter.result()
        if r is None:
            return
        for detector in detectors:
            detector.follow_noise(r.gyro_std, r.accel_std, r.gyro_filter_density, r.accel_filter_density)
        if kf is None:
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
        if g != self.gyro_noise or a != self.accel_noise:
            self.gyro_noise, self.accel_noise = g, a
            kf.set_imu_noise(g, a)
