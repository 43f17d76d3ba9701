"""Configuration of the navigator and its error-state filter: every tunable with
a default for a tractor with a Table 1 grade MEMS IMU and an RTK receiver.

SI units (docs/conventions.md): m, s, rad, rad/s, m/s, m/s^2. Noise densities
are one-sided continuous spectral densities given as their square roots
(e.g. rad/s/sqrt(Hz) = rad/sqrt(s)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from canav.nav.alignment import AlignmentConfig
from canav.nav.gnss_filter import GnssFilterConfig
from canav.nav.imu_spike import SpikeConfig
from canav.nav.innovation_monitor import InnovationMonitorConfig
from canav.nav.validate import require
from canav.nav.vibration_tone import ToneConfig
from canav.samples import FixMethod

_DEG = math.pi / 180.0


@dataclass
class ImuNoiseConfig:
    """Stochastic model of the inertial sensors (the G W term of X' = F X + G W)."""

    # White-noise densities of the reference IMU (docs/simulation.md): set them from
    # your IMU's datasheet or Allan variance. Inflating them "for safety" costs
    # accuracy where it matters most: a 10 s GNSS outage without wheel speed drifts
    # 1.5 m at 0.05 deg/s/sqrt(Hz) against 0.9 m at the true 0.015 (docs/nav-ins.md).
    gyro_noise: float = 0.015 * _DEG         # angle random walk [rad/s/sqrt(Hz)]
    accel_noise: float = 0.002                # velocity random walk [m/s^2/sqrt(Hz)]
    gyro_bias_rw: float = 0.0002 * _DEG       # random walk of the constant drift eps_b [rad/s/sqrt(s)]
    gyro_markov_std: float = 0.03 * _DEG      # steady-state sigma of the Gauss-Markov error eps_r [rad/s]
    gyro_markov_tau: float = 300.0            # correlation time of eps_r [s]
    accel_bias_rw: float = 0.0002             # random walk of the accelerometer bias nabla [m/s^2/sqrt(s)]
    gyro_scale_rw: float = 1e-5               # random walk of the gyro scale-factor errors [1/sqrt(s)]
    odo_scale_rw: float = 1e-5                # random walk of the wheel-speed scale factor [1/sqrt(s)]


@dataclass
class InitialUncertainty:
    """1-sigma of the error states when the filter starts."""

    yaw: float = 2.0 * _DEG                  # used when the heading source gives no sigma
    roll_pitch: float = 0.5 * _DEG           # floor for the aligner's levelling sigmas
    velocity: float = 0.2                    # [m/s]
    position: float = 0.1                    # [m], floor for the first fix's sigma
    gyro_bias: float = 0.4 * _DEG            # without a stationary bias estimate (Table 1)
    gyro_bias_floor: float = 0.02 * _DEG     # floor for the aligner's bias sigma
    accel_bias: float = 0.05                 # [m/s^2]
    gyro_scale: float = 0.03                 # Table 1: +-6 % sensitivity error
    gyro_misalignment: float = 0.002         # [rad] cross-coupling of the yaw rate into x, y
    odo_scale: float = 0.03                  # wheel radius / slip calibration


@dataclass
class GnssNoiseConfig:
    """Horizontal 1-sigma of a fix by method [m]; vertical = horizontal * vertical_ratio.
    Scaled by max(1, HDOP / hdop_nominal) when HDOP is known."""

    sigma_by_method: dict = field(default_factory=lambda: {
        FixMethod.RTK_FIXED: 0.01,
        FixMethod.RTK_FLOAT: 0.15,
        FixMethod.DGNSS: 0.5,
        FixMethod.PRECISE: 0.5,
        FixMethod.GNSS: 2.0,
        FixMethod.SIMULATOR: 0.01,
        FixMethod.MANUAL: 2.0,
    })
    sigma_unknown: float = 2.0               # method not known (129025 alone)
    vertical_ratio: float = 2.0
    hdop_nominal: float = 1.0
    hdop_max_scale: float = 20.0


@dataclass
class ReacquireFloor:
    """1-sigma added to the velocity and heading covariance when consistent
    rejected fixes are taken (beyond what the rejected innovations show):
    `heading` when the fixes jumped (the 12-state GNSS filter disagrees with
    the fix), `heading_ins_wrong` when they did not (the INS is wrong)."""

    velocity: float = 0.1                   # m/s
    heading: float = 0.5 * _DEG             # rad
    heading_ins_wrong: float = 5.0 * _DEG   # rad

    def __post_init__(self) -> None:
        require(self, non_negative=("velocity", "heading", "heading_ins_wrong"))


@dataclass
class NavConfig:
    """Every tunable of the navigator (docs/derivations/ins-filter.md explains them).

    Lever arms are body-frame FRD vectors from the IMU (the INS reference point).
    `NavConfig.from_control_point_levers` builds them from the lever arms
    *from the control point* that the rest of canav's configuration uses.
    """

    imu_to_antenna_b: tuple = (0.0, 0.0, 0.0)     # IMU -> GNSS antenna [m], FRD
    imu_to_control_b: tuple = (0.0, 0.0, 0.0)     # IMU -> rear-axle centre on the ground [m], FRD
    nhc: bool = True               # non-holonomic constraint (off = the paper's design as published)
    gyro_scale_states: bool = True  # 3 gyro scale-factor + 2 misalignment states (23 INS + 1 wheel-speed scale)
    use_gnss_attitude: bool = True  # pitch and heading from the 12-state filter (the paper's eq. 34 Z)
    use_zupt: bool = True          # zero-velocity / zero-angular-rate updates at rest
    use_speed: bool = True         # wheel / radar speed as a body-x velocity measurement
    coning_sculling: bool = True   # two-sample corrections from the previous sample (docs)
    # RTK error is not white at 10 Hz: multipath and the reference-station/atmosphere
    # residuals of a fixed solution wander by ~1 cm over minutes (receivers' own
    # "8 mm + 1 ppm" is mostly this part). 3 Gauss-Markov states model it, so the
    # position sigma does not shrink below what averaging correlated fixes gives
    # (docs/derivations/noise-latency-mount.md, "Time-correlated RTK error").
    gnss_bias: bool = True         # 3 states for the time-correlated RTK error
    gnss_bias_std: float = 0.01    # m, its steady-state sigma per axis (vertical x vertical_ratio)
    gnss_bias_tau: float = 60.0    # s, its correlation time (multipath 30-300 s)

    # --- GNSS latency (receive-to-measurement delay) as a filter state ---
    # the fix is the antenna position at t_meas - tau; tau is estimated (H column
    # -v_antenna); with the pipeline's `latency: auto` t_meas carries the running-
    # minimum mapping and tau is the receiver's unknown latency floor
    # Off for the navigator alone (GnssFix.t_meas is the time of validity); the
    # service's default `sensors.gnss.latency: auto` switches it on.
    latency_state: bool = False
    latency_init: float = 0.0        # s, initial estimate
    latency_init_std: float = 0.1    # s, receivers send fixes 20-150 ms after their time
    latency_rw: float = 1e-5         # s/sqrt(s), slow change of the latency floor (0.6 ms per hour)
    latency_min: float = -0.05       # s, the estimate is kept within [min, max]
    # on a straight line at constant speed a latency is an along-track offset, the
    # same as the GNSS bias's: the latency is a Schmidt "consider" state (uncertainty
    # carried, estimate kept) except while the yaw rate exceeds latency_turn_rate (0:
    # estimated from every measurement). Measured (canav.eval.realworld, tractor,
    # seeds 1-3, latency 39/110/115 ms at 10/5/4 Hz): estimated always, the filter
    # ends inconsistent at the low rates (15 % / 55 % of epochs inside 3 sigma);
    # as a consider state 100 % on every seed (docs/derivations/noise-latency-mount.md)
    latency_turn_rate: float = 3.0 * _DEG   # rad/s
    # the turn rate that test reads is the INS heading's change over this window (from
    # the state history, so at most history_length), confirmed by the GNSS velocity's
    # course over the same window from 1.5 m/s on (the smaller of the two; 0 when they
    # disagree): a momentary mean gyro rate of a vibrating IMU, or one bad sample,
    # passed 3 deg/s on a straight, and the INS heading of an aliased yaw-gyro tone on a
    # slow road turn (docs, "A turn is a turn of the heading", "... of the velocity")
    latency_turn_window: float = 1.0        # s
    latency_free_std: float = 0.0           # s, > 0: once the turns have brought its sigma below
                                            # this it is estimated from every measurement
    # > 0: the latency column is left out of the measurements until the vehicle first
    # turns this fast (t_meas taken as it is until then). Measured: with a true 60 ms
    # latency the straight before the first turn is then absorbed by the position and
    # GNSS-bias states and the filter ends inconsistent (latency -20 ms off at a sigma
    # of 5 ms, 65 % inside 3 sigma); so the default 0 uses it from the start and the
    # first straight's along-track sigma carries v sigma_tau (docs)
    latency_start_turn_rate: float = 0.0   # rad/s
    latency_max: float = 0.5

    # --- mount residual: pitch and yaw of the INS body axes against the vehicle ---
    # The IMU samples are rotated by imu_rotation (the configured mount) and by the
    # online estimate of the residual; roll about the direction of travel is not
    # observable in motion (`canav calibrate --roll`).
    imu_rotation: tuple = (0.0, 0.0, 0.0)   # deg: roll, pitch, yaw of the IMU axes in the vehicle frame
    mount_states: bool = True
    mount_init_std: float = 2.0 * _DEG      # rad, a mount "a few degrees" off after the configured rotation
    mount_rw: float = 0.002 * _DEG          # rad/sqrt(s), lets a mount settle (0.1 deg per hour)
    mount_max: float = 10.0 * _DEG          # rad, residual estimate bound

    # --- noise from the data (docs/derivations/noise-latency-mount.md) ---
    # while the vehicle stands (GNSS speed) the IMU's per-axis noise, vibration
    # included, is measured; the process noise is the larger of it and imu.* (the
    # configured values are floors). While driving the measurement noise of each
    # measurement type follows its innovations (covariance matching), bounded.
    noise_from_data: bool = True
    noise_gyro_max: float = 1.0 * _DEG      # rad/s/sqrt(Hz), ceiling of the measured gyro density
    noise_accel_max: float = 0.2            # m/s^2/sqrt(Hz), ceiling of the measured accel density
    adaptive_noise: bool = True
    adaptive_window: float = 30.0           # s, time constant of the innovation statistics
    adaptive_max_scale: float = 10.0        # ceiling of the R variance scale (floor 1)
    # while driving the process noise follows the whiteness of the GNSS position
    # innovations (adaptive_noise.ProcessNoiseScaler): their lag-one autocorrelation
    # above q_adapt_rho_high (too little gain: the IMU noisier than its Q, e.g. engine
    # vibration aliased near DC) raises the IMU's white-noise power by q_adapt_step
    # every 5 s, below q_adapt_rho_low lowers it, within [1, q_adapt_max_scale]. The
    # ceiling bounds what a fault can do (x1.25 per 5 s: 135 s to reach it); it is not a
    # model of the vibration: at 25 the road's aliased-vibration seeds stayed there, their
    # covariance too small in the GNSS gaps (inside 3 sigma 94 %; docs/derivations/
    # noise-latency-mount.md, "The ceiling")
    q_adapt: bool = True
    q_adapt_rho_high: float = 0.5
    q_adapt_rho_low: float = 0.25
    q_adapt_step: float = 1.25
    q_adapt_max_scale: float = 400.0
    # while the INS coasts (no fix taken for coast_adapt_after s) the same white-noise
    # power is scaled by what the ends of the earlier coasts showed (adaptive_noise.
    # CoastNoiseScaler: covariance matching of the fix that ends each coast of at least
    # coast_adapt_learn s, within [1, coast_adapt_max_scale]): an IMU error that wanders
    # over seconds (vibration aliased near DC) hardly shows from one fix to the next and
    # dominates a 15 s gap (docs/derivations/noise-latency-mount.md, "Coasting noise from
    # the gaps' ends")
    coast_adapt: bool = True
    coast_adapt_after: float = 2.0          # s
    coast_adapt_learn: float = 5.0          # s
    coast_adapt_max_scale: float = 100.0
    # the fixes that end a coast (no fix taken for coast_adapt_after s and none rejected:
    # the first, the next, and each after them while they fade): where the innovation lies outside what
    # P predicted, the navigation block of P (attitude, velocity, position) is faded by the
    # smallest lambda in [1, coast_fade_max] that makes its NIS its dimension (the
    # paper's fading factor, eq. 19-21, read in P's directions), before the gate and the
    # update (adaptive_noise.fading_factor; docs/derivations/noise-latency-mount.md,
    # "Fading at a coast's end"); 1: off
    coast_fade_max: float = 100.0
    # the attitude is faded at most to this sigma per axis: the error state's attitude is
    # a small angle, and far beyond its linear range a position fix turns the heading by
    # tens of degrees (adaptive_noise.coast_fading)
    coast_fade_attitude_max: float = 10.0 * _DEG   # rad
    # a fix beyond the gate this soon after a zero-velocity update is tested as the vehicle
    # pulling away before the stationary detector saw it: displaced along the body x axis,
    # at most as far as pull_away_accel carries it over the window (aiding.InsAiding.
    # _moved_from_rest)
    pull_away_window: float = 2.0           # s
    pull_away_accel: float = 3.0            # m/s^2, the most a vehicle pulls away with from rest

    imu: ImuNoiseConfig = field(default_factory=ImuNoiseConfig)
    init: InitialUncertainty = field(default_factory=InitialUncertainty)
    gnss: GnssNoiseConfig = field(default_factory=GnssNoiseConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)    # levelling, gyro bias, stationary
                                    # detector, heading from GNSS (min_heading_speed, max_heading_std)
    gnss_filter: GnssFilterConfig = field(default_factory=GnssFilterConfig)  # the 12-state filter (eq. 9-33)

    # --- timing ---
    cov_interval: float = 0.1       # s, covariance propagated with the accumulated transition
    max_imu_dt: float = 0.5         # s, a larger step between IMU samples is a gap (TIME_JUMP)
    time_jump_limit: float = 2.0    # s, backwards by more than this re-bases the clock
    history_length: float = 1.5     # s of past INS states kept for latency compensation
    gnss_gap: float = 0.5           # s without a used fix -> COASTING
    coast_limit: float = 40.0       # s of coasting -> INVALID (COAST_LIMIT)
    imu_fault_limit: float = 1.0    # s of unusable IMU data -> INVALID
    # a held (last good) IMU value bridges unusable samples; its error model:
    held_rate_rw: float = 1.0 * _DEG   # rad/s/sqrt(s), random walk of the true rate away from the held one
    held_rate_white: float = 0.1 * _DEG  # rad/sqrt(s), plus a white part (vibration)
    held_accel_rw: float = 0.5        # m/s^2/sqrt(s), the same for the specific force
    held_accel_white: float = 0.1     # m/s/sqrt(s)
    # IMU silence while GNSS continues: carry the attitude over it with the last
    # rates when the silence is short and the heading stays certain enough
    silence_bridge_max: float = 10.0          # s, a longer silence restarts the INS
    silence_max_yaw_std: float = 20.0 * _DEG  # rad, heading sigma after the bridge beyond which: restart
    silence_rate_rw: float = 3.0 * _DEG       # rad/s/sqrt(s), yaw-rate change over a silence (turn entry/exit)
    silence_course_min_speed: float = 0.5     # m/s, the GNSS course is a heading source above this
    silence_course_std_scale: float = 3.0     # the 12-state course sigma is optimistic in slow turns (x2-3)
    silence_tilt_rate: float = 0.5 * _DEG     # rad/s, roll/pitch change per s of silence (terrain), 1 sigma

    # --- measurement noise ---
    nhc_sigma_lat: float = 0.03     # m/s, lateral velocity of the rear axle
    nhc_sigma_vert: float = 0.03    # m/s, vertical velocity of the rear axle
    # rear-axle sideslip in turns (docs/derivations/ins-filter.md (c)): slip angle per lateral
    # acceleration, 1 sigma (tyre cornering stiffness: radial car tyres ~0.2/deg of load, so
    # 1 / (g 0.2) = 0.5 deg per m/s^2; bias-ply farm tyres softer), and the time over which the
    # slip stays the same (a turn), against which the NHC updates are not independent
    nhc_slip_gain: float = 0.5 * _DEG  # rad per m/s^2
    nhc_slip_tau: float = 3.0          # s
    nhc_interval: float = 0.2       # s between NHC pseudo-measurements with GNSS (coasting: every cov step)
    nhc_max_rate: float = 60 * _DEG  # rad/s, no NHC while rotating faster (skidding)
    heading_sigma_floor: float = 0.3 * _DEG   # rad, floor of the 12-state heading sigma
    pitch_sigma_floor: float = 0.5 * _DEG     # rad, floor of the 12-state pitch sigma
    heading_min_speed: float = 1.0            # m/s, no GNSS heading/pitch below this
    heading_turn_rate: float = 5.0 * _DEG     # rad/s, de-weighting: sigma *= 1 + (rate/this)^2
    # without the NHC the GNSS course is the only heading information in a turn:
    # it is used down to a lower speed and not de-weighted (its lever-arm
    # correction and its sigma from the 12-state filter remain)
    heading_min_speed_no_nhc: float = 0.5
    heading_turn_rate_no_nhc: float = math.inf
    heading_max_sigma: float = 5.0 * _DEG     # rad, a GNSS heading less certain is not used
    attitude_interval: float = 0.2            # s between pitch/heading measurements
    speed_sigma: float = 0.03                 # m/s, wheel / radar speed noise
    speed_sigma_rel: float = 0.01             # relative part of the speed noise
    speed_interval: float = 0.1               # s between speed updates
    speed_timeout: float = 0.5                # s, an older speed sample is not used for direction
    zupt_sigma: float = 0.01                  # m/s, zero-velocity pseudo-measurement
    zaru_sigma: float = 0.03 * _DEG           # rad/s, zero-angular-rate pseudo-measurement (0.1 s mean)
    zupt_max_speed: float = 0.3               # m/s, the stationary detector runs only below this
    reverse_speed: float = 0.2                # m/s, body-x speed below -this is reverse

    # --- innovation gating (chi-square) ---
    gate_position: float = 21.1     # chi2(3) at 99.99 %: a fix beyond is rejected
    # chi2(3) at 99 %: while the fixes just rejected point their own ways (a multipath burst),
    # a fix inside gate_position is taken only inside this and only where it is likelier a good
    # fix than one more of them (innovation_monitor.burst_likelier); otherwise it is one more
    gate_position_in_run: float = 11.3
    gate_attitude: float = 15.1     # chi2(1) at 99.99 %
    gate_nhc: float = 30.0          # chi2(2), beyond: sliding, NHC skipped
    gate_speed: float = 20.0        # chi2(1), beyond: wheel slip, skipped
    shift_accept_time: float = 1.0  # s of consecutive rejections (>= shift_accept_count) -> accept a shift
    shift_accept_count: int = 3
    shift_attitude_holdoff: float = 3.0  # s without 12-state attitude after an accepted shift
    # s after a reacquisition (consistent rejected fixes taken) during which the updates
    # estimate only attitude, velocity and position; the sensor, GNSS-bias, latency and
    # mount states are held (docs/derivations/innovation-monitor.md, "Reacquisition")
    reacquire_hold: float = 2.0
    # while a vibration tone the canceller has shown is not subtracted on a channel
    # (canav.nav.vibration_tone, loose_channels) and for tone_hold_after s after, the
    # updates hold the bias of the accelerometer axis that channel reads as (a consider
    # state; gyro x and accelerometer y: the lateral axis): the attitude the tone swings
    # is read as bias otherwise, and on a straight nothing takes that out again
    # (docs/derivations/noise-latency-mount.md, "A loose tone is no bias")
    tone_hold: bool = True
    tone_hold_after: float = 10.0
    # consecutive rejected fixes (INS filter): a consistent offset opens the
    # navigation covariance (issue 10 item 3, docs/derivations/innovation-monitor.md);
    # shift_accept_* above remain the rule of the 12-state filter's own gate
    innovation_monitor: InnovationMonitorConfig = field(default_factory=InnovationMonitorConfig)
    reacquire_floor: ReacquireFloor = field(default_factory=ReacquireFloor)
    # single-sample IMU spikes (issue 10 item 6)
    imu_spikes: SpikeConfig = field(default_factory=SpikeConfig)
    # a vibration tone aliased near 0 Hz, found in the samples and subtracted
    # (canav.nav.vibration_tone; docs/derivations/noise-latency-mount.md)
    vibration_tone: ToneConfig = field(default_factory=ToneConfig)

    # --- solution ---
    rate_window: float = 0.3          # s, line fit of the body rates evaluated at the sample time
    record_innovations: bool = False  # keep every innovation in Navigator.innovations (tests, eval)

    def __post_init__(self) -> None:
        self.imu_to_antenna_b = tuple(float(x) for x in self.imu_to_antenna_b)
        self.imu_to_control_b = tuple(float(x) for x in self.imu_to_control_b)
        if len(self.imu_to_antenna_b) != 3 or len(self.imu_to_control_b) != 3:
            raise ValueError("lever arms must have three components (FRD, metres)")
        if not all(math.isfinite(x) for x in self.imu_to_antenna_b + self.imu_to_control_b):
            raise ValueError("lever arms must be finite")
        self.imu_rotation = tuple(float(x) for x in self.imu_rotation)
        if len(self.imu_rotation) != 3 or not all(math.isfinite(x) and abs(x) <= 180.0 for x in self.imu_rotation):
            raise ValueError("imu_rotation must be three angles in degrees (roll, pitch, yaw), |angle| <= 180")
        if not self.latency_min < self.latency_max:
            raise ValueError("latency_min must be < latency_max")
        if self.adaptive_max_scale < 1.0 or self.adaptive_window <= 0:
            raise ValueError("adaptive_max_scale must be >= 1 and adaptive_window > 0")
        if self.cov_interval <= 0 or self.max_imu_dt <= 0 or self.coast_limit <= 0:
            raise ValueError("cov_interval, max_imu_dt and coast_limit must be positive")
        if not (self.nhc_slip_gain >= 0 and self.nhc_slip_tau >= 0):
            raise ValueError("nhc_slip_gain and nhc_slip_tau must be >= 0")
        require(self, positive=("gate_position", "gate_position_in_run", "latency_turn_window",
                                "coast_adapt_after", "coast_adapt_learn", "pull_away_accel"),
                non_negative=("reacquire_hold", "pull_away_window", "tone_hold_after"))
        if self.coast_adapt_max_scale < 1.0:
            raise ValueError(f"coast_adapt_max_scale: expected >= 1, got {self.coast_adapt_max_scale!r}")
        if not self.coast_fade_max >= 1.0:
            raise ValueError(f"coast_fade_max: expected >= 1, got {self.coast_fade_max!r}")
        if not self.coast_fade_attitude_max > 0.0:
            raise ValueError(f"coast_fade_attitude_max: expected > 0, got {self.coast_fade_attitude_max!r}")
        if self.coast_adapt_learn < self.coast_adapt_after:
            # a coast learnt from must have run with the scale it is normalised by
            raise ValueError(f"coast_adapt_learn: expected >= coast_adapt_after ({self.coast_adapt_after!r} s),"
                             f" got {self.coast_adapt_learn!r}")
        if self.latency_turn_window > self.history_length:
            raise ValueError(f"latency_turn_window: expected <= history_length ({self.history_length!r} s),"
                             f" got {self.latency_turn_window!r}")
        if self.gate_position_in_run > self.gate_position:
            raise ValueError(f"gate_position_in_run: expected <= gate_position ({self.gate_position!r}),"
                             f" got {self.gate_position_in_run!r}")

    @classmethod
    def from_control_point_levers(cls, imu_lever, antenna_lever, **kw) -> "NavConfig":
        """From lever arms measured from the control point (rear-axle centre on the
        ground) to the IMU and to the antenna, body FRD [m]."""
        return cls(**kw).with_control_point_levers(imu_lever, antenna_lever)

    def with_control_point_levers(self, imu_lever, antenna_lever) -> "NavConfig":
        """This configuration with the lever arms of the vehicle: the one
        conversion from the configuration's lever arms (from the control point to
        the IMU and to the antenna, body FRD [m]) to the navigator's (from the IMU)."""
        imu = np.asarray(imu_lever, dtype=float).reshape(3)
        ant = np.asarray(antenna_lever, dtype=float).reshape(3)
        return dataclasses.replace(self, imu_to_antenna_b=tuple(ant - imu), imu_to_control_b=tuple(-imu))

    def gnss_sigma(self, method, hdop) -> tuple[float, float]:
        """(horizontal, vertical) 1-sigma [m] of a fix."""
        g = self.gnss
        s = g.sigma_by_method.get(method, g.sigma_unknown) if method is not None else g.sigma_unknown
        if hdop is not None and math.isfinite(hdop) and hdop > 0:
            s *= min(g.hdop_max_scale, max(1.0, hdop / g.hdop_nominal))
        return s, s * g.vertical_ratio
