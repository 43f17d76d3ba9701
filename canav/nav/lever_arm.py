"""Lever-arm transfer between body points: position, covariance, velocity.

A lever arm is a body-frame (FRD) vector [m] named with its direction,
`imu_to_antenna_b` = the antenna's position relative to the IMU, resolved in the
body frame. For a body point P at l = imu_to_P_b:

    r_P = r_imu + C_b^n l                       (position)
    v_P^n = v_imu^n + C_b^n (w_eb^b x l)        (velocity; w_eb^b ~ w_nb^b on a tractor)
    d r_P = d r + [(C_b^n l) x] phi             (error, phi the attitude error)

Used by the navigator (antenna <-> IMU) and by guidance (the control point).
"""

from __future__ import annotations

import numpy as np

from canav.nav import attitude, earth
from canav.nav.solution import NavSolution
from canav.nav.state import D, E, N


def cross3(a, b) -> np.ndarray:
    """a x b of two 3-vectors in Python floats (np.cross costs ~10 us on 3-vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def body_point_velocity(c_bn: np.ndarray, v_ned, w_eb_b, imu_to_point_b) -> np.ndarray:
    """Velocity of a body point resolved in the body frame, C_n^b v + w_eb^b x l.

    Parameters
    ----------
    c_bn : (3, 3) C_b^n.
    v_ned : (3,) velocity of the IMU, NED [m/s].
    w_eb_b : (3,) body rate relative to the Earth, body frame [rad/s].
    imu_to_point_b : (3,) lever arm from the IMU to the point, FRD [m].
    """
    return c_bn.T @ v_ned + cross3(w_eb_b, imu_to_point_b)


def antenna_velocity_in_turn(v_imu_ned, c_bn: np.ndarray, w_b, imu_to_point_b) -> np.ndarray:
    """NED velocity of a body point for the latency column: v_imu + (w_d e_D) x (C_b^n l).

    The lever arm turns with the vehicle's turn rate only, w_d the vertical (NED
    down) part of the body rate w_b; the roll and pitch rates are left out. On a
    field they are mostly the IMU's vibration, which times a tall lever arm (a
    tractor's antenna 3 m above the IMU) made the column noisy and correlated with
    the attitude error of the same innovation (an errors-in-variables bias of the
    latency estimate; docs/derivations/noise-latency-mount.md, "The latency
    column"). The antenna's true velocity from rolling and pitching, left out, is
    centimetres per second; times a latency error of tens of milliseconds, a
    millimetre.
    """
    la = c_bn @ np.asarray(imu_to_point_b, dtype=float)
    w_d = float(c_bn[D] @ np.asarray(w_b, dtype=float))
    return np.asarray(v_imu_ned, dtype=float) + np.array([-w_d * la[E], w_d * la[N], 0.0])


def point_to_imu(lat: float, lon: float, h: float, v_point_ned, c_bn: np.ndarray, w_b,
                 imu_to_point_b) -> tuple[tuple[float, float, float], np.ndarray]:
    """The IMU's position and velocity from those of a body point (the antenna).

    Returns
    -------
    (lat, lon, h) of the IMU and its NED velocity v_P - C_b^n (w x l).
    """
    l = np.asarray(imu_to_point_b, dtype=float)
    v_imu = v_point_ned - c_bn @ cross3(w_b, l)
    return earth.offset_geodetic(lat, lon, h, -(c_bn @ l)), v_imu


def point_position(sol: NavSolution, imu_to_point_b) -> tuple[float, float, float]:
    """Geodetic position of a body point: r_point = r_imu + C_b^n l (l from the IMU, FRD)."""
    l = np.asarray(imu_to_point_b, dtype=float).reshape(3)
    c = attitude.euler_to_dcm(sol.roll, sol.pitch, sol.yaw)
    return earth.offset_geodetic(sol.lat, sol.lon, sol.height, c @ l)


def point_covariance(sol: NavSolution, imu_to_point_b) -> np.ndarray:
    """3x3 NED covariance of a body point's position: d(r_point) = dr + [(C l) x] phi,
    with the position-attitude cross-covariance when the solution carries it."""
    l = np.asarray(imu_to_point_b, dtype=float).reshape(3)
    c = attitude.euler_to_dcm(sol.roll, sol.pitch, sol.yaw)
    return _point_cov(sol, c @ l)


def point_position_and_covariance(sol: NavSolution, imu_to_point_b) -> tuple[tuple[float, float, float], np.ndarray]:
    """(point_position(sol, l), point_covariance(sol, l)) with one attitude matrix
    (the same values; guidance needs both for every control-point update)."""
    l = np.asarray(imu_to_point_b, dtype=float).reshape(3)
    c = attitude.euler_to_dcm(sol.roll, sol.pitch, sol.yaw)
    cl = c @ l
    return earth.offset_geodetic(sol.lat, sol.lon, sol.height, cl), _point_cov(sol, cl)


def _point_cov(sol: NavSolution, cl: np.ndarray) -> np.ndarray:
    a = attitude.skew(cl)
    p = np.asarray(sol.pos_cov_ned, dtype=float) + a @ np.asarray(sol.att_cov, dtype=float) @ a.T
    x = getattr(sol, "pos_att_cov", None)
    if x is not None:
        x = np.asarray(x, dtype=float)
        if x.shape == (3, 3) and np.isfinite(x).all():
            p = p + x @ a.T + a @ x.T
    return 0.5 * (p + p.T)
