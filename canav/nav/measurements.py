"""Measurement models of the INS error-state filter.

Each model returns (z, H, R): the innovation z = (computed measurement) -
(measured), z = H x + v for the error state x (computed minus true, the
sensor states the errors of the corrected sensor outputs), and the diagonal
of R (variances). The derivations are in docs/derivations/ins-filter.md,
"Measurements"; tests/nav/test_measurements.py checks every H against a
numerical Jacobian (the true state perturbed, z recomputed).

Lever arms are FRD vectors from the IMU (`imu_to_antenna_b`,
`imu_to_control_b`, canav.nav.lever_arm), measured in vehicle axes.

The optional latency (dtau, estimated minus true GNSS delay) and mount
(mu = (0, mu_pitch, mu_yaw), the INS body axes rotated by mu from the
vehicle's) columns are derived in docs/derivations/noise-latency-mount.md and
checked in tests/nav/test_latency_mount_rows.py.
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav import earth
from canav.nav.attitude import skew, wrap_pi
from canav.nav.lever_arm import body_point_velocity, cross3
from canav.nav.state import D, E, N, X, Y, Z, StateLayout

# rows of the body-frame velocity of a point
_LATERAL = slice(Y, Z + 1)      # (y, z): the non-holonomic constraint
_FORWARD = slice(X, X + 1)      # x: the wheel / radar speed
# the components of mu in the mount block: pitch, yaw (roll is not observable in motion)
_MOUNT_AXES = slice(Y, Z + 1)
# constant blocks of H (read-only: written into each H, never changed)
_I3 = np.eye(3)
_NEG_I3 = -_I3
_I3.setflags(write=False)
_NEG_I3.setflags(write=False)


def mount_velocity_columns(v_point_b: np.ndarray) -> np.ndarray:
    """3x2: the mount columns (mu_pitch, mu_yaw) of the rows of a body-point
    velocity measured in vehicle axes (NHC lateral / vertical, wheel speed
    forward). The vehicle-axis velocity is v^v = (I + [mu x]) v^b and the
    computed one v^b (mu_hat = 0 after feedback), so z = v^b = ... + [v^b x] mu:
    the columns (pitch, yaw) of [v^b x] (docs/derivations/noise-latency-mount.md)."""
    return skew(np.asarray(v_point_b, dtype=float))[:, _MOUNT_AXES]


def euler_jacobian(pitch: float, yaw: float) -> np.ndarray:
    """d(roll, pitch, yaw) / d(phi), 3x3, for ZYX Euler angles:

    d(roll)  = -(cos(yaw) phi_N + sin(yaw) phi_E) / cos(pitch),
    d(pitch) = sin(yaw) phi_N - cos(yaw) phi_E,
    d(yaw)   = -tan(pitch) (cos(yaw) phi_N + sin(yaw) phi_E) - phi_D.
    """
    sy, cy = math.sin(yaw), math.cos(yaw)
    cp = math.cos(pitch)
    tp = math.tan(pitch)
    return np.array([[-cy / cp, -sy / cp, 0.0],
                     [sy, -cy, 0.0],
                     [-tp * cy, -tp * sy, -1.0]])


# ------------------------------------------------------------------ GNSS position
def gnss_position(L: StateLayout, lat: float, lon: float, h: float, c_bn: np.ndarray,
                  imu_to_antenna_b: np.ndarray, fix_lat: float, fix_lon: float, fix_height: float | None,
                  sigma_h: float, sigma_v: float, gnss_bias=None,
                  v_antenna: np.ndarray | None = None, age: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The antenna position measured by GNSS (eq. 34, position rows).

    z = r_ant(INS) - (r_GNSS - b_r) = dr + [(C l) x] phi - b_r - v_ant dtau - C [l x] mu
    (+ white noise), with r_ant = r_imu + C_b^n l, NED at the fix.

    Latency (L.latency): the INS is looked up at t_rx - tau_hat while the fix is
    the antenna at t_rx - tau, so r_INS = r(t_rx - tau) - v_ant dtau + dr; the
    column is -v_antenna (0 without v_antenna). Mount (L.mount): the lever arm is
    measured in vehicle axes, the true point r + C (I - [mu x]) l, the columns
    -(C [l x]) of (pitch, yaw).

    Age: the fix is of the past (the INS is looked up in its history at the fix's
    time) while the error state is the filter's now, `age` seconds later. Over that
    time the position error grows by the velocity error, dr(fix) = dr - dv age,
    so the velocity columns are -age I (docs/derivations/noise-latency-mount.md,
    "The fix's age"); the attitude terms of dv over 0.1-0.5 s are second order.

    Parameters
    ----------
    L : the error-state layout.
    lat, lon, h : INS (IMU) position at the fix's time [rad, rad, m].
    c_bn : C_b^n at the fix's time.
    imu_to_antenna_b : lever arm, FRD [m].
    fix_lat, fix_lon, fix_height : the fix; fix_height None: horizontal rows only.
    sigma_h, sigma_v : the fix's 1-sigma, horizontal and vertical [m].
    gnss_bias : the estimated time-correlated GNSS error b_r (NED, with L.gnss_bias).
    v_antenna : NED velocity of the antenna at the fix's time [m/s] (the latency column).
    age : the filter's time minus the fix's time [s] (>= 0).

    Returns
    -------
    z (3,) or (2,), H (3 or 2, n), R (3,) or (2,).
    """
    la = c_bn @ imu_to_antenna_b
    lat_a, lon_a, h_a = earth.offset_geodetic(lat, lon, h, la)
    has_h = fix_height is not None
    h_fix = float(fix_height) if has_h else h_a
    z = earth.geodetic_difference_ned(lat_a, lon_a, h_a, fix_lat, fix_lon, h_fix)
    if L.gnss_bias is not None:
        z = z + np.array(gnss_bias)
    H = np.zeros((3, L.n))
    H[:, L.att] = skew(la)
    H[:, L.pos] = _I3
    if age > 0.0:
        H[:, L.vel] = -age * _I3
    if L.gnss_bias is not None:
        H[:, L.gnss_bias] = _NEG_I3
    if L.latency is not None and v_antenna is not None:
        H[:, L.latency] = -np.asarray(v_antenna, dtype=float).reshape(3, 1)
    if L.mount is not None:
        H[:, L.mount] = -(c_bn @ skew(imu_to_antenna_b))[:, _MOUNT_AXES]
    R = np.array([sigma_h * sigma_h, sigma_h * sigma_h, sigma_v * sigma_v])
    if not has_h:
        return z[N:D], H[N:D], R[N:D]
    return z, H, R


# ------------------------------------------------ pitch and heading (eq. 7-8, 34)
def gnss_attitude_reference(gf, c_bn: np.ndarray, roll: float, pitch: float, w_b: np.ndarray,
                            imu_to_antenna_b: np.ndarray, imu_to_control_b: np.ndarray,
                            direction: int) -> tuple[float, float, float, float]:
    """Heading and pitch of the vehicle from the 12-state GNSS filter `gf`.

    Heading: the antenna course corrected for the lever arm from the
    sideslip-free control point (eq. 7, GnssDynamicFilter.course_to_heading).
    Pitch: of the control point's velocity, along +-body x (eq. 8).

    Parameters
    ----------
    gf : GnssDynamicFilter (initialised).
    c_bn, roll, pitch : the INS attitude at the fix's time.
    w_b : body rate w_nb^b [rad/s] (mean over the covariance interval).
    direction : +1 forwards, -1 backwards.

    Returns
    -------
    (psi_ref, psi_std, theta_ref, theta_std) [rad]; psi_std inf when the
    course cannot carry the lever-arm correction.
    """
    psi_ref, psi_std = gf.course_to_heading(w_b, imu_to_antenna_b, roll, pitch, yaw_rate_std=math.radians(0.1),
                                            imu_to_nonslip_b=imu_to_control_b, direction=direction)
    v_p = gf.velocity_ned - c_bn @ cross3(w_b, imu_to_antenna_b - imu_to_control_b)
    vh = math.hypot(v_p[N], v_p[E])
    theta_ref = math.atan2(-v_p[D], vh)                               # eq. 8
    if direction < 0:
        theta_ref = -theta_ref
    pv = gf.velocity_cov
    sv_h = math.sqrt(max(0.5 * (pv[N, N] + pv[E, E]), 0.0))
    theta_std = math.sqrt(max(pv[D, D], 0.0) + (sv_h * math.tan(theta_ref)) ** 2) / max(vh, 1e-3)
    return psi_ref, psi_std, theta_ref, theta_std


def pitch_heading(L: StateLayout, pitch: float, yaw: float, psi_ref: float, sigma_psi: float | None,
                  theta_ref: float, sigma_theta: float | None, rates: tuple | None = None,
                  c_bn: np.ndarray | None = None):
    """INS pitch and heading minus references (eq. 34, attitude rows).

    z = (yaw - psi_ref, pitch - theta_ref) wrapped to [-pi, pi), rows of
    euler_jacobian; a row whose sigma is None is left out.

    Mount (L.mount): the references are the vehicle's; the INS body is
    C_b^n = C_v^n R(mu), a nav-frame rotation C_b^n mu, i.e. phi = -C_b^n mu:
    the columns -(rows of euler_jacobian) C_b^n[:, (pitch, yaw)] (c_bn None:
    the level-vehicle form, +1 on the own axis). Latency (L.latency, with
    `rates` = (pitch rate, yaw rate) [rad/s]): the reference is for
    t_rx - tau, the INS for t_rx - tau_hat: the column -rate.

    Returns
    -------
    (z, H, R) with 1 or 2 rows (heading first), or None without rows.
    """
    J = euler_jacobian(pitch, yaw)
    if L.mount is not None:
        Jm = -J @ c_bn[:, _MOUNT_AXES] if c_bn is not None else np.eye(3)[:, _MOUNT_AXES]
    rows, zs, rs, axes = [], [], [], []
    if sigma_psi is not None:
        rows.append(J[Z])
        zs.append(wrap_pi(yaw - psi_ref))
        rs.append(sigma_psi * sigma_psi)
        axes.append(Z)
    if sigma_theta is not None:
        rows.append(J[Y])
        zs.append(wrap_pi(pitch - theta_ref))
        rs.append(sigma_theta * sigma_theta)
        axes.append(Y)
    if not rows:
        return None
    H = np.zeros((len(rows), L.n))
    H[:, L.att] = rows
    if L.mount is not None:
        H[:, L.mount] = Jm[axes]
    if L.latency is not None and rates is not None:
        rate = {Y: float(rates[0]), Z: float(rates[1])}
        H[:, L.comp("latency", X)] = [-rate[a] for a in axes]
    return np.array(zs), H, np.array(rs)


# ----------------------------------------------------------- body-point velocity
def body_velocity_rows(L: StateLayout, c_bn: np.ndarray, v_ned: np.ndarray, w_b: np.ndarray,
                       imu_to_point_b: np.ndarray) -> np.ndarray:
    """3 rows of H for the body-frame velocity of a body point v_p^b = C_n^b v + w x l:

    d(v_p^b) = -C_n^b [v x] phi + C_n^b dv - [l x] (eps_b + eps_r + diag(w) s_g + (m_x, m_y, 0) w_z).
    """
    H = np.zeros((3, L.n))
    cnb = c_bn.T
    lx = skew(imu_to_point_b)
    H[:, L.att] = -cnb @ skew(v_ned)
    H[:, L.vel] = cnb
    mlx = -lx
    H[:, L.gyro_bias] = mlx
    H[:, L.gyro_markov] = mlx
    wb = np.asarray(w_b, dtype=float)
    if L.gyro_scale is not None:
        H[:, L.gyro_scale] = -lx * wb.reshape(1, 3)
    if L.gyro_misalignment is not None:
        H[:, L.gyro_misalignment] = -lx[:, X:Z] * float(wb[Z])
    return H


def correlated_as_white(tau: float, dt: float) -> float:
    """Sigma factor for an error correlated over `tau` applied as white noise
    every `dt`: the ~tau/dt updates it enters are not independent, so each
    gets the variance of their mean, sigma^2 tau/dt (at least sigma^2)."""
    return math.sqrt(max(1.0, tau / dt)) if dt > 0 else 1.0


def velocity_from_drift(L: StateLayout, drift, drift_std, sigma_floor: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The INS velocity error shown by a run of position innovations (INS minus fix)
    drifting at `drift` [m/s, NED; 2 components: horizontal only], the slope of their
    line (canav.nav.innovation_monitor.Verdict.rate), as a measurement of the
    velocity error.

    R per axis: the slope's noise from the fix noise (`drift_std`, Verdict.rate_std)
    plus, as the line also takes the INS's own acceleration error over the window,
    sigma_floor and 10 % of the drift (docs/derivations/innovation-monitor.md,
    "Reacquisition").

    Returns
    -------
    z (d,) = drift, H (d, n_state) = I on the velocity block, R (d,).
    """
    b = np.asarray(drift, dtype=float).reshape(-1)
    d = b.size
    H = np.zeros((d, L.n))
    for i in range(d):
        H[i, L.comp("vel", i)] = 1.0
    s = np.asarray(drift_std, dtype=float).reshape(-1) if drift_std is not None else np.zeros(d)
    s = np.where(np.isfinite(s), s, 0.0)
    R = s * s + sigma_floor ** 2 + (0.1 * float(np.linalg.norm(b))) ** 2
    return b, H, R


def nonholonomic(L: StateLayout, c_bn: np.ndarray, v_ned: np.ndarray, w_b: np.ndarray, w_ie_n: np.ndarray,
                 imu_to_control_b: np.ndarray, sigma_lat: float, sigma_vert: float, slip_gain: float = 0.0):
    """Non-holonomic constraint: the control point (rear axle on the ground)
    moves along body x, its lateral and vertical body velocities are zero.

    Parameters
    ----------
    w_b : corrected body rate w_ib^b [rad/s] (mean over the covariance interval).
    w_ie_n : Earth rate, NED [rad/s].
    slip_gain : rear-axle sideslip angle per lateral acceleration [rad/(m/s^2)]
        (1 sigma). A tyre's slip angle grows with its lateral force, so in a
        turn the axle moves sideways at v_y = v_x beta with |beta| ~ slip_gain
        |a_lat|, a_lat = w_z v_x: the lateral variance is
        sigma_lat^2 + (slip_gain v_x^2 w_z)^2 (docs/derivations/ins-filter.md (c)).

    Returns
    -------
    z (2,) = v_p^b (y, z), H (2, n), R (2,).
    """
    w_eb = w_b - c_bn.T @ w_ie_n
    vb = body_point_velocity(c_bn, v_ned, w_eb, imu_to_control_b)
    H = body_velocity_rows(L, c_bn, v_ned, w_b, imu_to_control_b)[_LATERAL]
    if L.mount is not None:
        H[:, L.mount] = mount_velocity_columns(vb)[_LATERAL]
    slip = slip_gain * vb[X] * vb[X] * w_eb[Z]           # v_x * beta, beta = slip_gain * a_lat
    return vb[_LATERAL], H, np.array([sigma_lat ** 2 + slip * slip, sigma_vert ** 2])


def wheel_speed(L: StateLayout, c_bn: np.ndarray, v_ned: np.ndarray, w_b: np.ndarray, w_ie_n: np.ndarray,
                imu_to_control_b: np.ndarray, speed: float, direction: int, odo_scale: float,
                sigma: float, sigma_rel: float):
    """Wheel or radar speed along body x at the control point, with the
    estimated scale factor: v_meas = direction speed / (1 + k).

    z = v_p^b(x) - v_meas; the odo_scale state is the relative error of the
    corrected speed, so its column is -v_meas. direction 0: the sign of the
    INS's own body-x velocity.

    Returns
    -------
    z (1,), H (1, n), R (1,) with sigma + sigma_rel |v_meas|.
    """
    w_eb = w_b - c_bn.T @ w_ie_n
    vb = body_point_velocity(c_bn, v_ned, w_eb, imu_to_control_b)
    if direction not in (-1, 1):
        direction = 1 if vb[X] >= 0 else -1
    v_meas = direction * float(speed) / (1.0 + odo_scale)
    H = body_velocity_rows(L, c_bn, v_ned, w_b, imu_to_control_b)[_FORWARD].copy()
    H[:, L.odo_scale] = -v_meas
    if L.mount is not None:
        H[:, L.mount] = mount_velocity_columns(vb)[_FORWARD]
    s = sigma + sigma_rel * abs(v_meas)
    return np.array([vb[X] - v_meas]), H, np.array([s * s])


# ------------------------------------------------------------ zero velocity / rate
def zero_rate_rows(L: StateLayout, w_b: np.ndarray) -> np.ndarray:
    """3 rows of H for the corrected gyro minus C_n^b w_ie^n at rest:
    eps_b + eps_r + diag(w) s_g + (m_x, m_y, 0) w_z."""
    H = np.zeros((3, L.n))
    H[:, L.gyro_bias] = _I3
    H[:, L.gyro_markov] = _I3
    wb = np.asarray(w_b, dtype=float)
    if L.gyro_scale is not None:
        H[:, L.gyro_scale] = np.diag(wb)
    if L.gyro_misalignment is not None:
        H[X, L.comp("gyro_misalignment", X)] = H[Y, L.comp("gyro_misalignment", Y)] = float(wb[Z])
    return H


def zero_velocity_rate(L: StateLayout, c_bn: np.ndarray, v_ned: np.ndarray, w_b: np.ndarray,
                       w_ie_n: np.ndarray, var_vel: float, var_rate: float):
    """ZUPT and ZARU at rest: velocity zero, body rate the Earth rate.

    Parameters
    ----------
    w_b : corrected body rate, mean over the covariance interval [rad/s].
    var_vel, var_rate : variances of the velocity and rate rows.

    Returns
    -------
    z (6,) = (v^n, w_b - C_n^b w_ie^n), H (6, n), R (6,).
    """
    H = np.zeros((6, L.n))
    H[0:3, L.vel] = _I3
    H[3:6] = zero_rate_rows(L, w_b)
    w_ie_b = c_bn.T @ w_ie_n
    z = np.concatenate([v_ned, w_b - w_ie_b])
    return z, H, np.array([var_vel] * 3 + [var_rate] * 3)
