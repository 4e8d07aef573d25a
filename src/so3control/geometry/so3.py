"""The rotation group SO(3): hat and vee, exponential and logarithm, projections and conversions.

Conventions (kept everywhere in the package):

- ``R`` maps body-frame vectors to the inertial frame; angular rates are body-frame.
- Quaternions are ``quat_wxyz`` = (w, x, y, z), unit norm, with ``R = R_from_quat_wxyz(q)`` the
  active rotation; q and −q give the same R.
- Euler angles ``euler_zyx`` = (yaw ψ, pitch θ, roll φ) in radians with R = Rz(ψ) Ry(θ) Rx(φ)
  (intrinsic Z-Y-X, scipy's ``Rotation.from_euler("ZYX", [ψ, θ, φ])``).

The public functions take and return numpy arrays. The ``*_t`` functions are the compiled
primitives on tuples (see ``_la``) that the simulation loop uses; the public ones call them, so
each formula is written once.
"""

from __future__ import annotations

import math

import numpy as np

from so3control._jit import jit
from so3control.geometry import _la

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "nearest_rotation",
    "rotation_residuals",
    "is_rotation",
    "quat_wxyz_from_R",
    "R_from_quat_wxyz",
    "euler_zyx_from_R",
    "R_from_euler_zyx",
    "rotation_angle",
]

# -- compiled primitives ----------------------------------------------------------------------


@jit
def exp_t(w):
    """Rodrigues' formula exp(hat(w)) = I + A hat(w) + B hat(w)², with series near w = 0."""
    th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    if th2 < 1e-8:
        A = 1.0 - th2 / 6.0 + th2 * th2 / 120.0
        B = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
    else:
        th = math.sqrt(th2)
        A = math.sin(th) / th
        # (1 − cos θ)/θ² as written: its cancellation (1e-11 relative at θ = 4e-3) is ~1e-16 absolute
        # in exp(hat w), below the round-off of storing it; 2 sin²(θ/2)/θ² leaves the drift of
        # |RᵀR − I| under a steady spin as it is (4.2e-12 after 1e5 steps at 40 rad/s either way)
        # and lets two runs of the normalisation test part further (its B follows θ's round-off)
        B = (1.0 - math.cos(th)) / th2
    x, y, z = w[0], w[1], w[2]
    # hat(w)² = w wᵀ − |w|² I
    return (
        1.0 + B * (x * x - th2), -A * z + B * x * y, A * y + B * x * z,
        A * z + B * x * y, 1.0 + B * (y * y - th2), -A * x + B * y * z,
        -A * y + B * x * z, A * x + B * y * z, 1.0 + B * (z * z - th2),
    )  # fmt: skip


@jit
def quat_from_R_t(R):
    """Unit quaternion (w, x, y, z) with w ≥ 0 from a rotation matrix (Shepperd's method)."""
    tr = R[0] + R[4] + R[8]
    if tr >= R[0] and tr >= R[4] and tr >= R[8]:
        s = math.sqrt(1.0 + tr) * 2.0
        q = (0.25 * s, (R[7] - R[5]) / s, (R[2] - R[6]) / s, (R[3] - R[1]) / s)
    elif R[0] >= R[4] and R[0] >= R[8]:
        s = math.sqrt(1.0 + R[0] - R[4] - R[8]) * 2.0
        q = ((R[7] - R[5]) / s, 0.25 * s, (R[1] + R[3]) / s, (R[2] + R[6]) / s)
    elif R[4] >= R[8]:
        s = math.sqrt(1.0 + R[4] - R[0] - R[8]) * 2.0
        q = ((R[2] - R[6]) / s, (R[1] + R[3]) / s, 0.25 * s, (R[5] + R[7]) / s)
    else:
        s = math.sqrt(1.0 + R[8] - R[0] - R[4]) * 2.0
        q = ((R[3] - R[1]) / s, (R[2] + R[6]) / s, (R[5] + R[7]) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


@jit
def R_from_quat_t(q):
    """Rotation matrix of the unit quaternion q = (w, x, y, z) (normalised first)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


@jit
def log_t(R):
    """Rotation vector w with exp(hat(w)) = R and |w| ≤ π, robust near 0 and π (via the quaternion)."""
    q = quat_from_R_t(R)
    vn = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if vn < 1e-12:
        return (2.0 * q[1], 2.0 * q[2], 2.0 * q[3])
    th = 2.0 * math.atan2(vn, q[0])
    return (th * q[1] / vn, th * q[2] / vn, th * q[3] / vn)


@jit
def R_from_euler_zyx_t(yaw, pitch, roll):
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return (
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )  # fmt: skip


@jit
def rotation_angle_t(R):
    """Angle of the rotation R in [0, π]: 2·atan2(|q_xyz|, |q_w|)."""
    q = quat_from_R_t(R)
    return 2.0 * math.atan2(math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), abs(q[0]))


# -- public numpy API -------------------------------------------------------------------------


def _vec3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"`{name}` must be a 3-vector, got shape {a.shape}")
    return a


def _mat3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3, 3):
        raise ValueError(f"`{name}` must be a 3x3 matrix, got shape {a.shape}")
    return a


def hat(w) -> np.ndarray:
    """Skew-symmetric matrix of w, shape (3, 3): hat(w) @ y == cross(w, y)."""
    return _la.as_array(_la.hat(tuple(_vec3(w, "w"))))


def vee(M) -> np.ndarray:
    """Inverse of hat, shape (3,); for a non-skew M it returns vee of its skew part."""
    return _la.as_array(_la.vee(_la.mat(_mat3(M, "M"))))


def exp(w) -> np.ndarray:
    """exp(hat(w)) for a rotation vector w [rad], shape (3, 3)."""
    return _la.as_array(exp_t(tuple(_vec3(w, "w"))))


def log(R) -> np.ndarray:
    """Rotation vector [rad] of R, |w| ≤ π, shape (3,). At exactly π the sign is arbitrary."""
    return _la.as_array(log_t(_la.mat(_mat3(R, "R"))))


def nearest_rotation(M) -> np.ndarray:
    """The rotation closest to M in the Frobenius norm (polar factor by SVD, det forced to +1)."""
    U, _, Vt = np.linalg.svd(_mat3(M, "M"))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def rotation_residuals(M) -> tuple[float, float]:
    """(det M, max |MᵀM − I|): how far M is from a rotation (1 and 0 for a rotation)."""
    M = _mat3(M, "M")
    with np.errstate(over="ignore", invalid="ignore"):  # entries of 1e200: inf residuals, no warning
        return float(np.linalg.det(M)), float(np.max(np.abs(M.T @ M - np.eye(3))))


def is_rotation(M, tol: float = 1e-6) -> bool:
    """True when M is finite, |det M − 1| ≤ tol and max |MᵀM − I| ≤ tol."""
    M = np.asarray(M, dtype=float)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        return False
    det, orth = rotation_residuals(M)
    return abs(det - 1.0) <= tol and orth <= tol


def quat_wxyz_from_R(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w ≥ 0, shape (4,)."""
    return np.array(quat_from_R_t(_la.mat(_mat3(R, "R"))))


def R_from_quat_wxyz(q) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z) (normalised first), shape (3, 3)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"`quat_wxyz` must have 4 entries (w, x, y, z), got shape {q.shape}")
    if not np.all(np.isfinite(q)) or not np.any(q):
        raise ValueError("`quat_wxyz` must be finite and non-zero")
    q = q / np.max(np.abs(q))  # first to O(1): the norm of (1e200, 1e200, 0, 0) or (1e-320, ...) is representable
    return _la.as_array(R_from_quat_t(tuple(q)))


def quat_xyzw_from_R(R) -> np.ndarray:
    """Unit quaternion in scalar-last order (x, y, z, w), w ≥ 0, shape (4,): RotorPy's and scipy's order."""
    q = quat_wxyz_from_R(R)
    return np.array([q[1], q[2], q[3], q[0]])


def R_from_quat_xyzw(q) -> np.ndarray:
    """Rotation matrix of the scalar-last quaternion (x, y, z, w) (RotorPy's and scipy's order)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"`quat_xyzw` must have 4 entries (x, y, z, w), got shape {q.shape}")
    return R_from_quat_wxyz(np.array([q[3], q[0], q[1], q[2]]))


def euler_zyx_from_R(R) -> np.ndarray:
    """(yaw, pitch, roll) [rad] with R = Rz(yaw) Ry(pitch) Rx(roll); pitch in [−π/2, π/2]."""
    R = _mat3(R, "R")
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([yaw, pitch, roll])


def R_from_euler_zyx(euler_zyx) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) from (yaw, pitch, roll) [rad], shape (3, 3)."""
    yaw, pitch, roll = _vec3(euler_zyx, "euler_zyx")
    return _la.as_array(R_from_euler_zyx_t(yaw, pitch, roll))


def rotation_angle(R) -> float:
    """Angle [rad] in [0, π] of the rotation R (use R = R_dᵀ R for the attitude error angle)."""
    return float(rotation_angle_t(_la.mat(_mat3(R, "R"))))
