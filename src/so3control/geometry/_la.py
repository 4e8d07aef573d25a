"""Allocation-free 3-vector and 3x3-matrix algebra on tuples.

A vector is a 3-tuple of floats, a matrix a 9-tuple in row-major order. Tuples live on the stack in
compiled code, so the closed loop allocates nothing per step; the same functions run uncompiled on
plain Python floats. ``vec``/``mat`` convert from numpy arrays, ``as_array`` back.
"""

from __future__ import annotations

import math

import numpy as np

from so3control._jit import jit

# -- conversion -------------------------------------------------------------------------------



@jit
def vec_at(a, i):
    """3-tuple from entries i, i+1, i+2 of a 1-D array."""
    return (a[i], a[i + 1], a[i + 2])


@jit
def mat_at(a, i):
    """9-tuple (row-major 3x3) from entries i .. i+8 of a 1-D array."""
    return (a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5], a[i + 6], a[i + 7], a[i + 8])


@jit
def store(out, i, v):
    """Write a tuple into out[i : i + len(v)]."""
    for k in range(len(v)):
        out[i + k] = v[k]


def mat(A) -> tuple:
    """9-tuple from a 3x3 array-like (Python side only)."""
    return tuple(float(x) for x in np.asarray(A, dtype=float).reshape(9))


def as_array(t) -> np.ndarray:
    """numpy array from a 3-tuple (shape (3,)) or 9-tuple (shape (3, 3))."""
    a = np.array(t, dtype=float)
    return a.reshape(3, 3) if a.size == 9 else a


# -- vectors ----------------------------------------------------------------------------------


@jit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@jit
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@jit
def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@jit
def axpy(s, a, b):
    """s*a + b."""
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


@jit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@jit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# -- matrices ---------------------------------------------------------------------------------



@jit
def matvec(M, v):
    """M v."""
    return (
        M[0] * v[0] + M[1] * v[1] + M[2] * v[2],
        M[3] * v[0] + M[4] * v[1] + M[5] * v[2],
        M[6] * v[0] + M[7] * v[1] + M[8] * v[2],
    )



@jit
def matmul(A, B):
    """A B."""
    return (
        A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
        A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
        A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
        A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
        A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
        A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
        A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
        A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
        A[6] * B[2] + A[7] * B[5] + A[8] * B[8],
    )


@jit
def transpose(A):
    return (A[0], A[3], A[6], A[1], A[4], A[7], A[2], A[5], A[8])


@jit
def matTmul(A, B):
    """Aᵀ B."""
    return matmul(transpose(A), B)


@jit
def madd(A, B):
    return (
        A[0] + B[0], A[1] + B[1], A[2] + B[2],
        A[3] + B[3], A[4] + B[4], A[5] + B[5],
        A[6] + B[6], A[7] + B[7], A[8] + B[8],
    )  # fmt: skip


@jit
def msub(A, B):
    return (
        A[0] - B[0], A[1] - B[1], A[2] - B[2],
        A[3] - B[3], A[4] - B[4], A[5] - B[5],
        A[6] - B[6], A[7] - B[7], A[8] - B[8],
    )  # fmt: skip


@jit
def mscale(s, A):
    return (
        s * A[0], s * A[1], s * A[2],
        s * A[3], s * A[4], s * A[5],
        s * A[6], s * A[7], s * A[8],
    )  # fmt: skip


@jit
def trace(A):
    return A[0] + A[4] + A[8]


@jit
def trace_minus(A):
    """tr(A) I − A: the matrix Ξ of the paper when A = R_c."""
    t = A[0] + A[4] + A[8]
    return (t - A[0], -A[1], -A[2], -A[3], t - A[4], -A[5], -A[6], -A[7], t - A[8])


@jit
def hat(v):
    """The skew matrix with hat(v) y = v × y."""
    return (0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)


@jit
def vee(M):
    """Inverse of hat, applied to the skew part of M: vee(hat(v)) = v."""
    return (0.5 * (M[7] - M[5]), 0.5 * (M[2] - M[6]), 0.5 * (M[3] - M[1]))



# -- scalar helpers ---------------------------------------------------------------------------


@jit
def sign(x):
    """sign(x) with sign(0) = 0."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@jit
def sig(x, p):
    """The signed power sign(x)·|x|^p, real for every x (the paper's fractional powers).
    p = ½ (ξ = 0.5 and the differentiator's middle term) takes the square root, 4x cheaper than pow."""
    a = abs(x)
    if a == 0.0:
        return 0.0
    r = math.sqrt(a) if p == 0.5 else a**p
    return r if x > 0.0 else -r


@jit
def sig3(v, p):
    """sig applied per component of a 3-vector."""
    return (sig(v[0], p), sig(v[1], p), sig(v[2], p))


@jit
def sig_pair(x, p):
    """(sig(x, p), sig(x, 2 − p)) with one power: |x|^(2−p) = x² / |x|^p."""
    a = abs(x)
    if a == 0.0:
        return 0.0, 0.0
    r = a**p
    if x > 0.0:
        return r, a * a / r
    return -r, -a * a / r


@jit
def sig_pair3(v, p):
    """``sig_pair`` per component of a 3-vector: the 3-tuples sig(v, p) and sig(v, 2 − p)."""
    a = sig_pair(v[0], p)
    b = sig_pair(v[1], p)
    c = sig_pair(v[2], p)
    return (a[0], b[0], c[0]), (a[1], b[1], c[1])
