"""The parts of the closed loop that do not depend on its components, compiled once for every
kernel (``_loop`` is the template the kernels copy; these it imports): the RKMK4 correction of
the exponential map, the sensors' reading, a log row, the in-loop metrics, the loop's settings,
and ``borrowed``, the arrays the loop uses without counting references."""

from __future__ import annotations

import math
from collections import namedtuple

import numba
from numba.core import types
from numba.extending import intrinsic

from so3control._jit import jit
from so3control.geometry import _la
from so3control.geometry.attitude_error import Psi_t, e_Omega_t, e_R_t
from so3control.geometry.so3 import exp_t, quat_from_R_t

# The loop's settings (``_loop``'s ``cfg``). Defined here, not in the template, so that every kernel
# passes the same named-tuple type: a class per kernel made numba compile ``log_row`` and
# ``accumulate`` again for each kernel (≈ 0.8 s of each kernel's cold compile).
LoopConfig = namedtuple("LoopConfig", (
    "sampled",  # 0 continuous-time controller, 1 sampled with zero-order hold
    "sample_every",  # steps per control period
    "T_ctrl",  # control period [s]
    "nc",  # controller state size
    "na",  # actuator state size
    "torque_state",  # index of the controller's torque in its state, or -1
    "alpha",  # the controller's normalisation (controllers.base.Controller)
    "delay",  # sensor delay [control periods]
    "log_every",  # steps per log row
    "onset",  # disturbance onset [s] (inf without disturbance)
    "theta_threshold",  # the settling threshold angle [rad]
    "omega_limit",  # |Omega| [rad/s] beyond which the run has diverged
))


if numba.config.DISABLE_JIT:
    def borrowed(arr):
        """The array itself (uncompiled, there are no reference counts to save)."""
        return arr
else:
    @intrinsic
    def borrowed(typingctx, arr):
        """A view of ``arr`` (the same data, shape and strides) without its memory-info pointer, so
        that compiled code counts no references to it: for arrays that the caller of the loop holds
        for the whole call (``run_chunk``'s arguments), and views of them.

        Why: numba counts a reference to an array at the entry of every compiled function that
        receives it and releases it at the exit, an atomic increment and decrement each, and its
        pruning pass leaves these in place where the function branches (``stage``, the monitor,
        a controller's law). With every array of the loop borrowed the counts compile to a test of a
        null pointer. The view must not outlive ``arr`` (nothing keeps ``arr`` alive for it)."""
        if not isinstance(arr, types.Array):
            return None

        def codegen(context, builder, sig, args):
            src = context.make_array(sig.args[0])(context, builder, value=args[0])
            view = context.make_array(sig.return_type)(context, builder)
            for field in ("nitems", "itemsize", "data", "shape", "strides"):
                setattr(view, field, getattr(src, field))
            view.meminfo = context.get_constant_null(types.MemInfoPointer(types.voidptr))
            view.parent = context.get_constant_null(types.pyobject)
            return view._getvalue()

        return arr(arr), codegen


@jit
def dexpinv_t(theta, Omega):
    """θ' for R = R0 exp(hat θ) with body rate Omega: Omega + ½ θ×Omega + (1/12) θ×(θ×Omega) + O(θ³)."""
    c1 = _la.cross(theta, Omega)
    return _la.add(Omega, _la.add(_la.scale(0.5, c1), _la.scale(1.0 / 12.0, _la.cross(theta, c1))))


@jit
def measure(R, Omega, k_s, noise, delay, meas):
    """What the controller reads at control sample k_s: noisy, and delay samples old."""
    if noise.shape[0] > 0:
        R = _la.matmul(R, exp_t((noise[k_s, 0], noise[k_s, 1], noise[k_s, 2])))
        Omega = _la.add(Omega, (noise[k_s, 3], noise[k_s, 4], noise[k_s, 5]))
    if delay == 0:
        return R, Omega
    slot = k_s % (delay + 1)
    for i in range(9):
        meas[slot, i] = R[i]
    for i in range(3):
        meas[slot, 9 + i] = Omega[i]
    old = (k_s - delay) % (delay + 1) if k_s >= delay else 0
    return ((meas[old, 0], meas[old, 1], meas[old, 2], meas[old, 3], meas[old, 4], meas[old, 5], meas[old, 6],
             meas[old, 7], meas[old, 8]), (meas[old, 9], meas[old, 10], meas[old, 11]))


@jit
def log_row(log, row, t, R, Omega, ref, x, cfg, tau, tau_a, d, aux):
    """Row ``row`` of the log: ``simulator.COLUMNS`` (and the actuator state after them)."""
    out = log[row]
    R_d, W_d = ref[0], ref[1]
    a = cfg.alpha
    out[0] = t
    _la.store(out, 1, quat_from_R_t(R))
    _la.store(out, 5, Omega)
    _la.store(out, 8, quat_from_R_t(R_d))
    _la.store(out, 12, W_d)
    _la.store(out, 15, e_R_t(R, R_d))
    _la.store(out, 18, e_Omega_t(R, R_d, Omega, W_d))
    _la.store(out, 21, tau)
    _la.store(out, 24, tau_a)
    for i in range(3):
        out[27 + i] = a * aux[i]  # dtau/dt
        out[33 + i] = a * aux[3 + i]  # d̄
    _la.store(out, 30, d)
    out[36] = Psi_t(R, R_d)
    for i in range(6):
        out[37 + i] = aux[6 + i]  # the law's s (16) and x1 (9), where it writes them (else NaN)
    for i in range(cfg.na):
        out[43 + i] = x[cfg.nc + i]


@jit
def accumulate(metrics, prev, tau, aux, h, t, theta, cfg, Omega):
    """Per-step metrics (``simulator.LOOP_METRICS``; angles in rad here, degrees in the result).
    prev holds last step's tau, dtau and a 'has previous' flag."""
    a = cfg.alpha
    if prev[6] > 0.0:
        jt = 0.0
        jd = 0.0
        tv = 0.0
        for i in range(3):
            dt_i = abs(tau[i] - prev[i])
            jt = max(jt, dt_i)
            tv += dt_i * dt_i
            jd = max(jd, abs(a * aux[i] - prev[3 + i]))
        metrics[0] = max(metrics[0], jd)  # NaN-free: max(x, NaN) keeps x
        metrics[1] = max(metrics[1], jt)
        metrics[2] += math.sqrt(tv)
        if t >= cfg.onset:  # the same after the onset, where the start-up transient is over
            metrics[11] = max(metrics[11], jd)
            metrics[12] = max(metrics[12], jt)
    metrics[3] += h * _la.dot(tau, tau)
    for i in range(3):
        prev[i] = tau[i]
        prev[3 + i] = a * aux[i]
    prev[6] = 1.0
    metrics[4] = max(metrics[4], theta)
    metrics[5] += h * theta * theta
    after = t >= cfg.onset
    if after:
        metrics[6] = max(metrics[6], theta)
    if theta > cfg.theta_threshold:
        if after:
            metrics[8] = t + h
        else:
            metrics[7] = t + h
    metrics[9] = max(metrics[9], abs(tau[0]), abs(tau[1]), abs(tau[2]))
    metrics[10] = max(metrics[10], _la.norm(Omega))
