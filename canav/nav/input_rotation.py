"""The rotation applied to every IMU sample: the configured mount and the online
mount residual.

The IMU's axes (after the slot mapping) are turned onto the vehicle's by
C_m = R(mu) C_cfg: C_cfg from NavConfig.imu_rotation (roll, pitch, yaw of the
IMU axes in the vehicle frame, degrees, ZYX), R(mu) the residual that the INS
filter's `mount` block estimates (pitch and yaw; roll about the direction of
travel is not observable in motion, `canav calibrate --roll` measures it at
rest). The residual's feedback rotates this input rotation, the INS attitude
and the body-frame sensor corrections together, so the physical IMU's attitude
is unchanged and the INS body stays the vehicle
(docs/derivations/noise-latency-mount.md, "Mount residual").

Plain Python floats for the per-sample rotation (it runs at the IMU rate).
"""

from __future__ import annotations

import math

import numpy as np

from canav.nav import attitude
from canav.nav.state import X, Y, Z

_IDENTITY_ROWS = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


class InputRotation:
    """C_imu^vehicle: configured mount x online residual.

    Parameters
    ----------
    imu_rotation_deg : (roll, pitch, yaw) of the IMU axes in the vehicle frame [deg].
    mount_max : bound of the residual's pitch and yaw against the configured
        rotation [rad]; a feedback that would pass it is refused.
    """

    def __init__(self, imu_rotation_deg=(0.0, 0.0, 0.0), mount_max: float = math.radians(10.0)):
        r0 = [math.radians(float(x)) for x in imu_rotation_deg]
        self.configured = attitude.euler_to_dcm(*r0)
        self.mount_max = float(mount_max)
        self._set(self.configured.copy())

    def _set(self, c: np.ndarray) -> None:
        self.dcm = c
        # None while it is the identity: the samples pass untouched (the rows compared
        # as floats: np.array_equal(c, I) without its array overhead, at every mount feedback)
        rows = tuple(c.ravel().tolist())
        self._rows = None if rows == _IDENTITY_ROWS else rows

    @property
    def identity(self) -> bool:
        return self._rows is None

    def apply(self, v: tuple) -> tuple:
        """A body-frame 3-vector of the IMU (rate or specific force) in vehicle axes."""
        m = self._rows
        if m is None:
            return v
        x, y, z = v
        return (m[0] * x + m[1] * y + m[2] * z, m[3] * x + m[4] * y + m[5] * z,
                m[6] * x + m[7] * y + m[8] * z)

    def rotate(self, mu_pitch: float, mu_yaw: float) -> np.ndarray | None:
        """The input rotation becomes R(mu) C_m, mu = (0, mu_pitch, mu_yaw).
        Returns R(mu) (for the attitude and the corrections), or None when the
        residual against the configured mount would pass mount_max (unchanged)."""
        r = attitude.rotvec_to_dcm((0.0, mu_pitch, mu_yaw))
        new = r @ self.dcm
        res = attitude.dcm_to_euler(new @ self.configured.T)
        if max(abs(attitude.wrap_pi(res[Y])), abs(attitude.wrap_pi(res[Z]))) > self.mount_max:
            return None
        self._set(new)
        return r

    @property
    def residual(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) [rad] of the estimated rotation on top of the configured one."""
        r = attitude.dcm_to_euler(self.dcm @ self.configured.T)
        return (attitude.wrap_pi(r[X]), attitude.wrap_pi(r[Y]), attitude.wrap_pi(r[Z]))


def vehicle_attitude_map(C_bn: np.ndarray, att: slice, mount: slice | None, n: int) -> np.ndarray:
    """A (3 x n): the error of the vehicle's attitude from the INS error state,
    psi = A e (nav-frame rotation vector, the attitude-error convention).

    Without a mount block psi = phi. With it, the INS body b is rotated from the
    vehicle v by the residual mu, x^b = (I - [mu x]) x^v, so
    C_v^n = C_b^n (I - [mu x]) and psi = phi - C_b^n (0, mu_pitch, mu_yaw)
    (docs/derivations/smoother.md, section 4; noise-latency-mount.md, "Mount
    residual"). The solution's attitude is the INS body's, whose mount estimate is
    zero after every feedback, so its covariance is A P A^T.

    Parameters
    ----------
    C_bn : (3, 3) body-to-NED direction cosine matrix of the solution.
    att, mount : the attitude and mount blocks of the state (mount None when off).
    n : the state's size.
    """
    A = np.zeros((3, n))
    A[:, att] = np.eye(3)
    if mount is not None:
        A[:, mount] = -np.asarray(C_bn)[:, 1:3]
    return A
