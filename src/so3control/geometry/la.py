"""Allocation-free 3-vector and 3x3-matrix algebra on tuples, for writing compiled components.

The public face of the package's own ``_la`` (a vector is a 3-tuple, a matrix a row-major
9-tuple): ``add``, ``sub``, ``scale``, ``axpy``, ``dot``, ``norm``, ``cross``, ``matvec``,
``matmul``, ``matTmul``, ``transpose``, ``madd``, ``msub``, ``mscale``, ``trace``,
``trace_minus``, ``hat``, ``vee``, ``sign``, ``sig``, ``sig3``, ``vec_at``, ``mat_at``, ``store``.
Every function is compiled, and callable from a law compiled with ``so3control.jit``.
"""

from so3control.geometry._la import (  # noqa: F401
    add,
    axpy,
    cross,
    dot,
    hat,
    madd,
    mat_at,
    matmul,
    matTmul,
    matvec,
    mscale,
    msub,
    norm,
    scale,
    sig,
    sig3,
    sign,
    store,
    sub,
    trace,
    trace_minus,
    transpose,
    vec_at,
    vee,
)
