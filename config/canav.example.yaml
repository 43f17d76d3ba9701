# canav configuration (the one documented example; every key is listed here).
# `canav run --config /etc/canav/canav.yaml`, `canav replay LOG --config FILE`.
# Units: SI (m, s, rad) unless a key's name or comment says otherwise.
# Lever arms: body frame FRD (x forward, y right, z down) [m], measured FROM the
# control point = centre of the rear axle on the ground (docs/conventions.md).
# An unknown key is an error; a key left out takes the default shown here.

bus:
  interface: socketcan        # python-can interface: socketcan (tractor), virtual (tests)
  channel: can0               # can0 / vcan0 / a virtual bus name
  bitrate: 250000             # bit/s (ISOBUS 250 kbit/s; set by systemd-networkd for socketcan)
  receive_own_messages: false # do not read back our own frames
  kernel_filters: true        # kernel CAN filters: only the PGNs canav reads reach Python
  reconnect_min: 0.5          # s, first delay before reopening a lost interface
  reconnect_max: 10.0         # s, the delay doubles up to this

node:                         # ISO 11783-5 NAME and address claim
  identity_number: 1          # 21 bits, unique per manufacturer
  manufacturer_code: 0        # 11 bits; 0 = none assigned (experimental use): a product sends its maker's code (also in 65482/65483)
  function: 23                # 8 bits (ISO 11783 function code)
  function_instance: 0        # 5 bits
  ecu_instance: 0             # 3 bits
  device_class: 0             # 7 bits (0 non-specific)
  device_class_instance: 0    # 4 bits
  industry_group: 2           # 3 bits, 2 = agriculture
  preferred_address: 0x90     # claimed first (0..253)
  arbitrary_address_capable: true  # on losing the address, claim a free one in 128..247

sensors:
  imu:                        # J1939 ARI (61482) + ACCS (61485)
    sources: [0x80]           # allowed source addresses (null: any)
    gyro_axes: ["+roll", "+pitch", "+yaw"]                    # ARI slot (with sign) for body x, y, z
    accel_axes: ["+longitudinal", "+lateral", "+vertical"]    # ACCS slot (with sign) for body x, y, z
    pairing_window: 0.005     # s, ARI and ACCS of one epoch arrive at most this far apart
  gnss:                       # NMEA 2000 129025 / 129029 / 129026 / 129539
    sources: [0x1C]
    rapid: auto               # 129025 as fixes: auto (only while no 129029), always, never
    latency: auto             # t_meas of a fix from 129029's time of fix: auto (offset, and the
                              # receiver's latency floor estimated online by the navigator),
                              # offset (running minimum of receive time - time of fix, + latency_floor),
                              # utc (receive clock is UTC), off
    latency_floor: 0.0        # s, smallest latency of the receiver (added to the estimate)
    latency_window: 60.0      # s, window of the running minimum
    max_latency: 1.0          # s, a larger apparent latency restarts the estimate (clock step)
  speed:                      # 65096 wheel-based / 65097 ground-based speed
    sources: [0xF0]
  steering:                   # 44032 Guidance Machine Status of the steering controller
    sources: null

vehicle:                      # lever arms from the control point, body FRD [m]
  imu: [0.5, 0.0, -1.0]
  antenna: [1.5, 0.0, -3.0]
  hitch: null                 # e.g. [-1.2, 0.0, -0.5]; informational
  imu_rotation: [0.0, 0.0, 0.0]  # deg, roll, pitch, yaw of the IMU axes in the vehicle frame (after
                              # the axis mapping); roll from `canav calibrate --roll`, pitch and yaw
                              # residuals are also estimated online

navigation:                   # any field of canav.nav.config.NavConfig (its defaults otherwise)
  nhc: true                   # non-holonomic constraint (false = the paper's design)
  coast_limit: 40.0           # s of GNSS coasting before the position is flagged invalid
  imu:                        # nested: ImuNoiseConfig
    gyro_noise: 0.000262      # rad/s/sqrt(Hz) (0.015 deg/s/sqrt(Hz)), from the IMU datasheet
    accel_noise: 0.002        # m/s^2/sqrt(Hz), from the IMU datasheet
  gnss:                       # nested: GnssNoiseConfig
    sigma_by_method:          # horizontal 1-sigma [m] by fix method
      rtk_fixed: 0.01
      rtk_float: 0.15
  alignment:                  # nested: AlignmentConfig (docs/nav-align.md); angles in rad
    window: 1.0               # s, stationary detector's statistics window
    min_window_samples: 5     # fewer samples in the window: not stationary
    accel_std_max: 0.1        # m/s^2, per-axis std of the specific force at rest
    accel_mag_tol: 0.2        # m/s^2, | |mean f| - g | allowed at rest
    gyro_std_max: 0.008726646259971648 # rad/s (0.5 deg/s), per-axis std of the rate at rest
    gyro_mag_max: 0.03490658503988659 # rad/s (2 deg/s), |mean rate| at rest
    gravity: 9.80665          # m/s^2, for the magnitude test
    max_gap: 0.5              # s, a larger IMU step restarts the window
    speed_hint_max: 0.1       # m/s, an external speed above this vetoes "stationary"
    speed_hint_nsigma: 3.0    # ... and above this many of its own sigmas
    speed_hint_timeout: 1.0   # s, an older speed hint is ignored
    min_level_time: 1.0       # s of stationary data before levelling
    min_level_samples: 5
    relevel_time: 10.0        # s; a later stationary period this long replaces the levelling
    guard: 0.3                # s, newest stationary samples held back (motion onset)
    accel_noise_std: 0.01     # m/s^2, floor of the per-sample accelerometer std
    gyro_noise_std: 0.00034906585039886593 # rad/s (0.02 deg/s), floor of the per-sample gyro std
    accel_bias_std: 0.05      # m/s^2, unknown accelerometer bias -> levelling error floor
    gyro_bias_prior_std: 0.006981317007977318 # rad/s (0.4 deg/s), gyro bias prior without stationary data
    gyro_bias_stability_std: 0.00017453292519943296 # rad/s (0.01 deg/s), bias variation within a stationary period
    motion_window: 0.5        # s of IMU data averaged for levelling while moving
    motion_rate_max: 0.08726646259971647 # rad/s (5 deg/s), no levelling while moving faster than this rate
    min_heading_speed: 1.0    # m/s, heading from the GNSS course above this
    max_heading_std: 0.05235987755982989 # rad (3 deg), a less certain heading is refused
  innovation_monitor:         # nested: consecutive rejected fixes, bad or the filter wrong (docs/derivations/innovation-monitor.md)
    alpha: 0.0001             # false-alarm probability of one test on zero-mean (multipath) rejections
    min_count: 5              # rejections before the first test
    max_count: 10             # the window: the latest rejections ...
    window: 5.0               # ... of at most this many s
  imu_spikes:                 # nested: single-sample IMU spikes, bridged like a missing half
    k: 4.0                    # times the recent spread of the one-step differences ...
    gyro_jump: 2.6179938779914944 # rad/s^2 (150 deg/s^2) ... plus the vehicle's largest change in one interval
    accel_jump: 30.0          # m/s^3
    fault_window: 60.0        # s; fault_count spikes in it -> IMU_FAULT
    fault_count: 3
  vibration_tone:             # nested: an engine harmonic aliased near 0 Hz, found in the IMU's samples
    enabled: true             # and subtracted (docs/derivations/noise-latency-mount.md)
    multiples: [1, 2]         # heterodynes at 1 and 2 x the IMU's rate (a jittering sample clock);
                              # add 0 for a steady-clock IMU (it then also finds a periodic motion)
    window: 20.0              # s of 0.1 s block means searched
    detect_ratio: 10.0        # a peak over its neighbourhood, on min_channels of the six channels
    min_channels: 3
    validate: 3.0             # s over which the subtraction must pay, per channel
    bandwidth: 1.0            # Hz; a tone not subtracted raises the process noise by power / bandwidth
  gnss_filter:                # nested: GnssFilterConfig, the 12-state filter (eq. 9-33)
    jerk_rate_psd_h: 0.1      # m^2/s^7, white jerk rate, north and east
    jerk_rate_psd_v: 0.01     # m^2/s^7, vertical
    init_vel_std: 5.0         # m/s, velocity prior at (re-)initialisation
    init_acc_std: 2.0         # m/s^2
    init_jerk_std: 2.0        # m/s^3
    no_height_std: 100.0      # m, height prior when the first fix has none
    adaptive: true            # adaptive fading factor (eq. 17-33); false: plain Kalman filter
    fading_confidence: 0.99   # chi-square confidence of the fading thresholds (eq. 31)
    fading_max: 1000.0        # upper limit of the fading factor
    max_dt: 2.0               # s, a larger gap between fixes re-initialises
    recentre_distance: 20.0   # m, the metric origin follows the vehicle

guidance:
  line:                       # an AB / A+ / curve / pivot line (canav.guidance.loaders) ...
    type: ab
    name: field 7
    a: [52.0, 10.0]           # [lat_deg, lon_deg(, h)]
    b: [52.0027, 10.0]
  line_file: null             # ... or a GeoJSON / KML / ISOXML file (not both)
  line_select: 0              # line of line_file: index or name
  control_socket: /run/canav/guidance.sock   # `canav line` talks to this (null: off)
  engage_on_start: false      # armed at start: steers by itself as soon as every condition holds
                              # (line, valid navigation, accuracy, steering controller ready, speed),
                              # once; after a fault or a disengage only the operator engages again
  steering_address: 0xFF      # destination of 44288 Guidance System Command (255: global)
  settings:                   # any field of canav.guidance.guidance.GuidanceConfig
    swath_width: 6.0          # implement width [m]
    speed_min: 0.5            # m/s, steering window
    speed_max: 8.0
    controller:               # canav.guidance.steering.ControllerConfig
      kind: lookahead         # lookahead | pure_pursuit

outputs:
  rates:                      # Hz (0 = not sent); scheduled on sensor time, at most the IMU rate
    position_rapid: 10.0      # 129025
    cog_sog: 4.0              # 129026
    gnss_position: 1.0        # 129029 (method 6 = dead reckoning while coasting)
    heading: 10.0             # 127250
    rate_of_turn: 10.0        # 127251
    attitude: 1.0             # 127257
    cross_track: 1.0          # 129283
    vehicle_direction_speed: 0.0   # 65256
    vehicle_position: 1.0     # 65267
    guidance_command: 10.0    # 44288 to guidance.steering_address
    status: 1.0               # canav status, proprietary 65482
  priorities: {}              # PGN -> priority overrides, e.g. {129025: 2}
  xte_sign: signalk           # 129283: signalk (+ = right of the line, steer left) | opencpn (negated)

silence:
  imu: 1.0                    # s without an IMU epoch -> INVALID (IMU_SILENT); before, predicted (IMU_DEGRADED)
  gnss: 2.0                   # s without GNSS frames -> GNSS_SILENT in the status frame
  error_rate: 10.0            # decode errors per second -> INPUT_ERRORS in the status frame

recording:
  enabled: false              # record the raw bus (every received frame) as candump -L
  path: /var/lib/canav/bus.log   # rotated to bus.log.1, .2, ...
  max_bytes: 50000000
  backups: 5

service:
  log_level: info             # debug | info | warning | error (to stderr, journald)
  status_interval: 5.0        # s between systemd STATUS= updates
  watchdog: true              # WATCHDOG=1 when systemd sets WatchdogSec
