"""Attitude algebra: DCMs, ZYX Euler angles, quaternions, rotation vectors.

C_b^n rotates body (FRD) vectors into the navigation frame (NED):
C_b^n = R_z(yaw) R_y(pitch) R_x(roll). Quaternions are scalar first,
q = [w, x, y, z], and q_b^n represents the same rotation as C_b^n. Every
function takes any 4-sequence; the product and the normalisation (the
per-sample paths) return tuples of floats, the conversions numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    r = (a + math.pi) % (2.0 * math.pi) - math.pi
    # just below -pi, the modulo rounds to 2 pi and the result to +pi
    return -math.pi if r >= math.pi else r


def wrap_2pi(a: float) -> float:
    """Angle wrapped to [0, 2 pi)."""
    r = a % (2.0 * math.pi)
    return 0.0 if r >= 2.0 * math.pi else r


def skew(v) -> np.ndarray:
    """Cross-product matrix: skew(a) @ b == cross(a, b)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def euler_to_dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """C_b^n from ZYX Euler angles (the corrected form of the paper's eq. 1,
    written for NED and FRD instead of the paper's ENU)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    sy, cy = math.sin(yaw), math.cos(yaw)
    return np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


def dcm_to_euler(c: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of C_b^n; yaw in [0, 2 pi)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(c[2, 0]))))
    roll = math.atan2(float(c[2, 1]), float(c[2, 2]))
    yaw = wrap_2pi(math.atan2(float(c[1, 0]), float(c[0, 0])))
    return roll, pitch, yaw


def quat_multiply(p, q) -> tuple:
    """Hamilton product p * q (apply q first, then p) of two 4-sequences, as a
    tuple of floats (the per-sample paths: a 4-array costs more than its arithmetic)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def quat_normalise(q) -> tuple:
    """The unit quaternion of a 4-sequence, scalar part >= 0, as a tuple of floats."""
    w, x, y, z = q
    w, x, y, z = float(w), float(x), float(y), float(z)   # (a generator costs ~0.5 us more)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def quat_conj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def rotvec_to_quat(v) -> np.ndarray:
    """Quaternion of a rotation by |v| about v / |v| (series near zero)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    a2 = x * x + y * y + z * z
    if a2 < 1e-12:
        s = 0.5 - a2 / 48.0
        w = 1.0 - a2 / 8.0
    else:
        a = math.sqrt(a2)
        s = math.sin(0.5 * a) / a
        w = math.cos(0.5 * a)
    return np.array([w, s * x, s * y, s * z])


def quat_to_rotvec(q) -> np.ndarray:
    q = np.array(quat_normalise(q))
    vn = math.sqrt(float(q[1:] @ q[1:]))
    if vn < 1e-12:
        return 2.0 * q[1:]
    a = 2.0 * math.atan2(vn, float(q[0]))
    return q[1:] * (a / vn)


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    w, x, y, z = float(w), float(x), float(y), float(z)
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])


def dcm_to_quat(c: np.ndarray) -> np.ndarray:
    """Shepperd's method: numerically safe for every rotation."""
    tr = float(c[0, 0] + c[1, 1] + c[2, 2])
    cands = [tr, float(c[0, 0]), float(c[1, 1]), float(c[2, 2])]
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (c[2, 1] - c[1, 2]) / (4 * w), (c[0, 2] - c[2, 0]) / (4 * w), (c[1, 0] - c[0, 1]) / (4 * w)]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * c[0, 0] - tr)
        q = [(c[2, 1] - c[1, 2]) / (4 * x), x, (c[0, 1] + c[1, 0]) / (4 * x), (c[0, 2] + c[2, 0]) / (4 * x)]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * c[1, 1] - tr)
        q = [(c[0, 2] - c[2, 0]) / (4 * y), (c[0, 1] + c[1, 0]) / (4 * y), y, (c[1, 2] + c[2, 1]) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * c[2, 2] - tr)
        q = [(c[1, 0] - c[0, 1]) / (4 * z), (c[0, 2] + c[2, 0]) / (4 * z), (c[1, 2] + c[2, 1]) / (4 * z), z]
    return np.array(quat_normalise(q))


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(quat_normalise((
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )))


def quat_to_euler(q: np.ndarray) -> tuple[float, float, float]:
    return dcm_to_euler(quat_to_dcm(q))


def rotvec_to_dcm(v) -> np.ndarray:
    """Rodrigues' formula."""
    return quat_to_dcm(rotvec_to_quat(v))
