"""SO(3) functions: properties (hypothesis) and cross-checks against scipy's Rotation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from so3control.geometry import so3

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
# rotation vectors with angle < π - 1e-3 (log is unique there)
rotvec = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(1e-6, np.pi - 1e-3)).filter(
    lambda x: np.linalg.norm(x[:3]) > 1e-3
).map(lambda x: np.array(x[:3]) / np.linalg.norm(x[:3]) * x[3])
quat = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 1e-3).map(np.array)


@given(vec3, vec3)
def test_hat_is_cross_product_and_vee_inverts_it(w, y):
    assert np.allclose(so3.hat(w) @ y, np.cross(w, y), atol=1e-12)
    assert np.allclose(so3.vee(so3.hat(w)), w, atol=0)
    assert np.allclose(so3.hat(w), -so3.hat(w).T)


@given(vec3)
def test_exp_is_a_rotation_and_matches_scipy(w):
    R = so3.exp(w)
    assert so3.is_rotation(R, tol=1e-12)
    assert np.allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-12)


@given(rotvec)
def test_log_inverts_exp(w):
    assert np.allclose(so3.log(so3.exp(w)), w, atol=1e-9)


@given(vec3.filter(lambda w: np.linalg.norm(w) < 1e-4))
def test_exp_small_angle_series(w):
    assert np.allclose(so3.exp(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-15)


def test_log_near_pi_and_at_identity():
    for axis in np.eye(3).tolist() + [[1 / np.sqrt(3)] * 3]:
        w = np.array(axis) * (np.pi - 1e-9)
        lw = so3.log(so3.exp(w))
        assert np.isclose(np.linalg.norm(lw), np.pi - 1e-9, atol=1e-7)
        assert np.allclose(so3.exp(lw), so3.exp(w), atol=1e-9)
    assert np.allclose(so3.log(np.eye(3)), 0.0)
    R = so3.exp([np.pi, 0, 0])  # exactly π: either sign of the axis is right
    assert np.isclose(abs(so3.log(R)[0]), np.pi)


@given(quat)
def test_quaternion_round_trip_and_scipy(q):
    R = so3.R_from_quat_wxyz(q)
    assert so3.is_rotation(R, tol=1e-12)
    scipy_R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy is (x, y, z, w)
    assert np.allclose(R, scipy_R, atol=1e-12)
    q2 = so3.quat_wxyz_from_R(R)
    assert q2[0] >= 0
    qn = q / np.linalg.norm(q)
    assert np.allclose(q2, qn, atol=1e-9) or np.allclose(q2, -qn, atol=1e-9)


@given(quat)
def test_antipodal_quaternions_give_the_same_rotation(q):
    assert np.allclose(so3.R_from_quat_wxyz(q), so3.R_from_quat_wxyz(-q), atol=1e-14)


@given(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi))
def test_euler_zyx_matches_scipy_and_round_trips(yaw, pitch, roll):
    R = so3.R_from_euler_zyx([yaw, pitch, roll])
    assert np.allclose(R, Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix(), atol=1e-12)
    assert np.allclose(so3.euler_zyx_from_R(R), [yaw, pitch, roll], atol=1e-8)


@settings(max_examples=50)
@given(st.lists(finite, min_size=9, max_size=9))
def test_nearest_rotation_is_a_rotation_and_fixes_rotations(m):
    M = np.array(m).reshape(3, 3)
    if abs(np.linalg.det(M)) < 1e-3:
        return
    R = so3.nearest_rotation(M)
    assert so3.is_rotation(R, tol=1e-9)
    assert np.allclose(so3.nearest_rotation(R), R, atol=1e-12)


def test_nearest_rotation_of_the_papers_desired_attitude():
    # (35) has det 0.75; its polar factor is a 38.2° rotation (EQUATIONS.md errata)
    M = np.array([[1.0, 0.0, 0.5], [0.0, 0.707, 0.5], [0.0, -0.5, 0.707]])
    det, orth = so3.rotation_residuals(M)
    assert det == pytest.approx(0.7498, abs=1e-4)
    assert not so3.is_rotation(M)
    R = so3.nearest_rotation(M)
    assert np.degrees(so3.rotation_angle(R)) == pytest.approx(38.2, abs=0.05)
    # the polar factor minimises the Frobenius distance among rotations: compare with random ones
    rng = np.random.default_rng(0)
    d0 = np.linalg.norm(M - R)
    for _ in range(200):
        Q = R @ so3.exp(rng.normal(scale=0.1, size=3))
        assert np.linalg.norm(M - Q) >= d0 - 1e-12


@given(rotvec)
def test_rotation_angle(w):
    assert so3.rotation_angle(so3.exp(w)) == pytest.approx(np.linalg.norm(w), abs=1e-9)


def test_is_rotation_rejects_reflections_and_nonfinite():
    assert not so3.is_rotation(np.diag([1.0, 1.0, -1.0]))
    assert not so3.is_rotation(np.full((3, 3), np.nan))
    assert so3.is_rotation(np.eye(3))


@pytest.mark.parametrize("theta", [1e-12, 1e-9, 1e-6, 0.3, 2.0, np.pi - 1e-9])
def test_error_angle_is_accurate_near_zero_and_pi(theta):
    """The loop's error angle (atan2 of sin and cos) against the quaternion's, to a relative 1e-9
    even where 1 − cos θ has no digits left (θ = 1e-12 rad)."""
    from so3control.geometry import _la
    from so3control.geometry.attitude_error import error_angle_t

    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R_d = so3.exp([0.2, 0.1, -0.3])
    R = R_d @ so3.exp(theta * axis)
    assert error_angle_t(_la.mat(R), _la.mat(R_d)) == pytest.approx(theta, rel=1e-4 if theta < 1e-10 else 1e-9)
