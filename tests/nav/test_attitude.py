"""Attitude algebra (canav/nav/attitude.py): property tests and comparison with
scipy.spatial.transform.Rotation, an independent implementation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from canav.nav import attitude as att

roll_s = st.floats(-math.pi + 1e-9, math.pi - 1e-9)
pitch_s = st.floats(-math.radians(89.0), math.radians(89.0))
yaw_s = st.floats(0.0, 2 * math.pi - 1e-9)
vec = st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)).map(np.array)
quat_s = st.tuples(*[st.floats(-1.0, 1.0)] * 4).map(np.array).filter(lambda q: np.linalg.norm(q) > 0.1)
SETTINGS = settings(max_examples=150, deadline=None)


def same_rotation_quat(p, q, tol=1e-9):
    return min(np.linalg.norm(p - q), np.linalg.norm(p + q)) < tol


# --------------------------------------------------------------------- wraps
@given(st.floats(-1e4, 1e4, allow_nan=False))
@example(-math.pi)
@example(math.pi)
@example(-math.pi - 4.440892098500626e-16)
@example(math.pi - 4.440892098500626e-16)
@example(-1e-300)
@example(3 * math.pi)
@SETTINGS
def test_wrap_pi_range_and_congruence(a):
    w = att.wrap_pi(a)
    assert -math.pi <= w < math.pi
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))


@given(st.floats(-1e4, 1e4, allow_nan=False))
@example(-1e-17)
@example(2 * math.pi)
@example(-2 * math.pi)
@example(-4.440892098500626e-16)
@SETTINGS
def test_wrap_2pi_range_and_congruence(a):
    w = att.wrap_2pi(a)
    assert 0.0 <= w < 2 * math.pi
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))


# ---------------------------------------------------------------- DCM, Euler
@given(roll_s, pitch_s, yaw_s)
@SETTINGS
def test_euler_dcm_matches_scipy_and_is_orthonormal(r, p, y):
    c = att.euler_to_dcm(r, p, y)
    ref = Rotation.from_euler("ZYX", [y, p, r]).as_matrix()    # intrinsic z-y'-x''
    assert np.allclose(c, ref, atol=1e-12)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-12)


@given(roll_s, pitch_s, yaw_s)
@SETTINGS
def test_euler_dcm_round_trip(r, p, y):
    r2, p2, y2 = att.dcm_to_euler(att.euler_to_dcm(r, p, y))
    assert abs(att.wrap_pi(r2 - r)) < 1e-9
    assert abs(p2 - p) < 1e-9
    assert abs(att.wrap_pi(y2 - y)) < 1e-9
    assert 0.0 <= y2 < 2 * math.pi


def test_euler_conventions_by_hand():
    # yaw 90 deg: body x (forward) points east
    assert np.allclose(att.euler_to_dcm(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # pitch +10 deg nose up: body x has a negative down (= up) component
    assert att.euler_to_dcm(0, math.radians(10), 0)[2, 0] == pytest.approx(-math.sin(math.radians(10)))
    # roll +10 deg right side down: body y has a positive down component
    assert att.euler_to_dcm(math.radians(10), 0, 0)[2, 1] == pytest.approx(math.sin(math.radians(10)))


# --------------------------------------------------------------- quaternions
@given(roll_s, pitch_s, yaw_s)
@SETTINGS
def test_euler_quat_dcm_agree(r, p, y):
    q = att.euler_to_quat(r, p, y)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12) and q[0] >= 0.0
    assert np.allclose(att.quat_to_dcm(q), att.euler_to_dcm(r, p, y), atol=1e-12)
    ref = Rotation.from_euler("ZYX", [y, p, r]).as_quat()      # scalar last
    assert same_rotation_quat(q, np.r_[ref[3], ref[:3]])
    r2, p2, y2 = att.quat_to_euler(q)
    assert abs(att.wrap_pi(r2 - r)) < 1e-9 and abs(p2 - p) < 1e-9 and abs(att.wrap_pi(y2 - y)) < 1e-9


@given(quat_s)
@SETTINGS
def test_dcm_quat_round_trip_every_rotation(q):
    q = att.quat_normalise(q)
    c = att.quat_to_dcm(q)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-12)
    assert same_rotation_quat(att.dcm_to_quat(c), q, 1e-9)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_dcm_to_quat_near_180_degrees(axis):
    # Shepperd's branches other than the trace one
    v = np.zeros(3)
    v[axis] = math.pi - 1e-7
    c = Rotation.from_rotvec(v).as_matrix()
    q = att.dcm_to_quat(c)
    assert np.allclose(att.quat_to_dcm(q), c, atol=1e-12)


@given(quat_s, quat_s, vec)
@SETTINGS
def test_quat_product_composes_rotations(p, q, v):
    p, q = att.quat_normalise(p), att.quat_normalise(q)
    pq = att.quat_multiply(p, q)
    assert np.allclose(att.quat_to_dcm(pq), att.quat_to_dcm(p) @ att.quat_to_dcm(q), atol=1e-12)
    # the vector rotation q v q* equals C v
    vq = np.r_[0.0, v]
    rot = att.quat_multiply(att.quat_multiply(q, vq), att.quat_conj(q))
    assert np.allclose(rot[1:], att.quat_to_dcm(q) @ v, atol=1e-12)
    assert np.allclose(att.quat_multiply(q, att.quat_conj(q)), [1, 0, 0, 0], atol=1e-12)


# ---------------------------------------------------------- rotation vectors
@given(vec)
@example(np.array([1e-8, -2e-8, 3e-9]))
@example(np.zeros(3))
@SETTINGS
def test_rotvec_matches_scipy_and_round_trips(v):
    assert np.allclose(att.rotvec_to_dcm(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    q = att.rotvec_to_quat(v)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    n = float(np.linalg.norm(v))
    assume(n < math.pi - 1e-6)     # the rotation vector is unique below pi
    assert np.allclose(att.quat_to_rotvec(q), v, atol=1e-10)


@given(vec, vec)
@SETTINGS
def test_rotvec_composition(a, b):
    """R(a) R(b) == R(c) with c the rotation vector of q(a) q(b)."""
    qa, qb = att.rotvec_to_quat(a), att.rotvec_to_quat(b)
    c = att.quat_to_rotvec(att.quat_multiply(qa, qb))
    assert np.allclose(att.rotvec_to_dcm(c), att.rotvec_to_dcm(a) @ att.rotvec_to_dcm(b), atol=1e-10)
    # rotations about one axis add their angles
    u = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5])
    x, y = float(a[0]) / 3, float(b[1]) / 3
    assert np.allclose(att.rotvec_to_dcm(u * x) @ att.rotvec_to_dcm(u * y), att.rotvec_to_dcm(u * (x + y)), atol=1e-12)


@given(vec, vec)
@SETTINGS
def test_skew_is_cross_product(a, b):
    assert np.allclose(att.skew(a) @ b, np.cross(a, b), atol=1e-12)
    assert np.allclose(att.skew(a), -att.skew(a).T)


def test_small_rotation_is_first_order():
    phi = np.array([1e-4, -2e-4, 3e-4])
    assert np.allclose(att.rotvec_to_dcm(phi), np.eye(3) + att.skew(phi), atol=1e-7)
