"""The vehicle attitude error from the INS body's error and the mount residual
(canav.nav.input_rotation.vehicle_attitude_map), against rotation matrices built
from the definitions: C_b^n(true) = exp([phi x]) C_b^n, x^b = R(mu)^T x^v."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from canav.nav import attitude
from canav.nav.input_rotation import vehicle_attitude_map
from canav.nav.state import ins_layout_for

LAY = ins_layout_for(gyro_scale=False, gnss_bias=True, latency=True, mount=True)


def test_map_is_the_first_order_rotation_of_the_true_vehicle_attitude():
    rng = np.random.default_rng(3)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)
        C_bn = attitude.euler_to_dcm(roll, pitch, yaw)
        e = np.zeros(LAY.n)
        e[LAY.att] = rng.normal(0.0, 1e-4, 3)
        e[LAY.mount] = rng.normal(0.0, 1e-4, 2)
        phi, mu = e[LAY.att], np.array([0.0, *e[LAY.mount]])
        C_bn_true = Rotation.from_rotvec(phi).as_matrix() @ C_bn
        C_vb = Rotation.from_rotvec(-mu).as_matrix()            # x^b = R(mu)^T x^v, to first order I - [mu x]
        C_vn_true = C_bn_true @ C_vb
        psi = Rotation.from_matrix(C_vn_true @ C_bn.T).as_rotvec()
        A = vehicle_attitude_map(C_bn, LAY.att, LAY.mount, LAY.n)
        np.testing.assert_allclose(A @ e, psi, atol=1e-7)       # second-order terms ~1e-8


def test_level_vehicle_heading_variance_by_hand():
    """Level, heading yaw: psi_D = phi_D - mu_yaw, so var = P_DD + P_yy - 2 P_Dy."""
    yaw = 0.7
    C_bn = attitude.euler_to_dcm(0.0, 0.0, yaw)
    A = vehicle_attitude_map(C_bn, LAY.att, LAY.mount, LAY.n)
    P = np.eye(LAY.n) * 1e-6
    d, my = LAY.comp("att", 2), LAY.comp("mount", 1)
    P[d, d], P[my, my] = 4e-4, 3e-4
    P[d, my] = P[my, d] = 3.2e-4
    assert math.isclose((A @ P @ A.T)[2, 2], 4e-4 + 3e-4 - 2 * 3.2e-4, rel_tol=1e-12)


def test_without_mount_block_it_is_the_body_attitude():
    lay = ins_layout_for(gyro_scale=False, latency=True)
    A = vehicle_attitude_map(np.eye(3), lay.att, None, lay.n)
    assert np.array_equal(A[:, lay.att], np.eye(3)) and np.count_nonzero(A) == 3
