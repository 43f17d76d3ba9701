"""Read-only diagnostics of the Navigator beyond the solution: the GNSS latency
and mount residual estimates with their sigmas, the process noise in use and
the measurement-noise scales (canav.eval.realworld and tools/nav_consistency.py
read them by these names)."""

from __future__ import annotations


class NavDiagnostics:
    """Mixed into canav.nav.navigator.Navigator (uses its aiding, rotation and noise)."""

    @property
    def latency_estimate(self) -> float:
        """Estimated GNSS delay [s] subtracted from every fix's t_meas (0 without the state)."""
        return self.aiding.tau_gnss

    @property
    def gnss_latency(self) -> float:
        """The same as latency_estimate (the name canav.eval.realworld reads)."""
        return self.aiding.tau_gnss

    @property
    def latency_std(self) -> float:
        """1-sigma of latency_estimate [s] (nan before the filter runs / without the state)."""
        return self.aiding.latency_std

    @property
    def mount_residual(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) [rad] of the estimated rotation on top of the configured
        imu_rotation (roll stays 0: not observable in motion)."""
        return self.rotation.residual

    @property
    def mount_std(self) -> tuple[float, float]:
        """1-sigma [rad] of the mount residual's (pitch, yaw) (nan before the filter runs)."""
        return self.aiding.mount_std

    @property
    def gyro_noise(self) -> float:
        """Gyro white-noise density of the process noise in use [rad/s/sqrt(Hz)]."""
        return self.noise.gyro_noise

    @property
    def accel_noise(self) -> float:
        """Accelerometer white-noise density in use [m/s^2/sqrt(Hz)]."""
        return self.noise.accel_noise

    @property
    def process_noise_scale(self) -> float:
        """The scale of the IMU's white-noise power in use (ProcessNoiseScaler's, times
        CoastNoiseScaler's while the INS coasts; 1: none)."""
        return self.noise.scale

    @property
    def r_scale(self) -> dict:
        """Covariance-matching scalers of R by measurement type (canav.nav.adaptive_noise)."""
        return self.aiding.r_scale
