"""The closed loop, written once: plant (1), controller, reference, disturbance, actuator, sensors.

This file is the template of the compiled loop. ``_kernel`` writes a copy of it for each
combination of components a run uses, with the block between the ``components`` markers replaced
by imports of those components' compiled functions, and imports the copy by name, so numba
inlines the components into the loop and keeps the compiled machine code on disk (see
``_kernel``). The same copy runs uncompiled under ``NUMBA_DISABLE_JIT=1``.

The bound names:

- ``controller_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux)``
  (``controllers.base``);
- ``reference_law(t, p) -> (R_d, Omega_d, dOmega_d, ddOmega_d)`` (``references``);
- ``disturbance(t, R, Omega, dp) -> d``: generated, the sum of the run's disturbance laws
  ``law(t, R, Omega, p)`` over dp = (p of each term) (``disturbances``);
- ``applied_law(tau_cmd, x, i, p)``, ``rates_law(tau_cmd, x, dx, i, p)`` (``actuators``);
- ``monitor_law(t, h, R, Omega, ref, x, d, aux, mon, ms)``: the controller's in-loop check of its
  theory (``monitor``; ``monitor.no_monitor``, which compiles to nothing, for the others);
- ``user_metrics(t, h, R, Omega, R_d, tau, tau_a, d, mm, mp)``: generated, every step, each of the
  run's own in-loop metrics ``law(t, h, R, Omega, R_d, tau, tau_applied, d, m, p)`` on its memory
  ``mm[i]`` (``metrics.LoopMetric``); nothing without one;
- ``INTEGRATOR``, ``TABLEAU``: the run's integrator (``integrators``), constants of the kernel: 0 the
  RKMK4 step and 1 the Euler step written out in ``run_chunk``, 2 ``tableau_step`` of the Butcher
  tableau TABLEAU. The branch is on a constant, so only the kernel's own step is compiled in.

State y = (R (9, row-major), Omega (3), controller state (nc), actuator state (na)). The loop's
settings come in ``cfg`` (``_loop_parts.LoopConfig``); the step methods, control modes, logging and
in-loop metrics are described in ``simulator``.
"""

from __future__ import annotations

import math

from so3control._jit import jit, jit_inline, jit_nogil
from so3control.components.plant import dOmega_t
from so3control.geometry import _la
from so3control.geometry.attitude_error import error_angle_t
from so3control.geometry.so3 import exp_t
from so3control.loop._loop_parts import LoopConfig, accumulate, borrowed, dexpinv_t, log_row, measure  # noqa: F401 (LoopConfig: simulator reads it from the kernel)

# <components> (replaced in every generated kernel by the imports of the run's components)
controller_law = reference_law = disturbance = applied_law = rates_law = monitor_law = user_metrics = None
INTEGRATOR, TABLEAU = 0, (0.0,) * 64
# </components>

MAX_STAGES = 7  # of an integrator's tableau (``integrators.MAX_STAGES``)
WORK_ROWS = 6 + MAX_STAGES  # of run_chunk's ``work``: x, xtmp, the four RK4 slopes, a tableau's stage slopes


@jit_inline
def control(t, R, Omega, ref, x, cfg, cp, ap, dc, aux):
    """The controller's torque [N·m]: its law on the normalised body J/α (``controllers.base``),
    told the torque its torque state receives from the actuators; dc gets its state derivative."""
    a = cfg.alpha
    tau_applied = (0.0, 0.0, 0.0)
    if cfg.torque_state >= 0:
        tau_cmd = _la.scale(a, _la.vec_at(x, cfg.torque_state))
        tau_applied = _la.scale(1.0 / a, applied_law(tau_cmd, x, cfg.nc, ap))
    tau = controller_law(t, R, Omega, ref[0], ref[1], ref[2], ref[3], tau_applied, x, cp, dc, aux)
    return _la.scale(a, tau)


@jit_inline
def stage(t, R, Omega, x, ref, cfg, cp, dp, ap, J, Jinv, dx, aux, tau_hold, d_extra, R_c, W_c, ctrl_now, advance):
    """Closed-loop right-hand side at one stage: dx/dt of x = (controller state, actuator state)
    into dx. Returns (tau_cmd, tau_applied, d, dOmega/dt).

    ctrl_now: the controller is evaluated here, on the attitude and rate it reads (R_c, W_c): at
    every stage in continuous time (R_c, W_c = R, Omega); when sampled, at the first stage of a
    control sample (the measurement), its state then advanced by one control period (if
    ``advance``), and the torque returned is the one held until the next sample. Otherwise the
    torque is tau_hold. Sampled, the controller's part of dx is zero. One function for both, so that
    the law is compiled into the loop at one place per call of stage."""
    d = _la.add(disturbance(t, R, Omega, dp), d_extra)
    if ctrl_now:
        tau = control(t, R_c, W_c, ref, x, cfg, cp, ap, dx, aux)
    else:
        tau = tau_hold
    if cfg.sampled:
        if ctrl_now and advance:
            for i in range(cfg.nc):
                x[i] += cfg.T_ctrl * dx[i]
        for i in range(cfg.nc):
            dx[i] = 0.0
    tau_a = applied_law(tau, x, cfg.nc, ap)
    rates_law(tau, x, dx, cfg.nc, ap)
    return tau, tau_a, d, dOmega_t(Omega, tau_a, d, J, Jinv)


@jit
def tableau_step(t, h, R, Omega, x, a1, k1, xtmp, ks, W3, rp, cfg, cp, dp, ap, J, Jinv, aux, th, d_extra, tb):
    """One step of the explicit Runge-Kutta-Munthe-Kaas method of Butcher tableau ``tb``
    (``integrators.Integrator.packed``: s, A (MAX_STAGES², row-major), b, c): stage i at
    R exp(θ̂_i), θ_i = h Σ_j a_ij K_j with K_j = dexpinv(θ_j, Ω_j); returns (R, Omega), advances x."""
    nx = len(x)
    s = int(tb[0])
    nb = 1 + MAX_STAGES * MAX_STAGES
    for i in range(3):
        W3[0, i] = Omega[i]  # K_1 = dexpinv(0, Ω) = Ω
        W3[MAX_STAGES, i] = a1[i]
    for i in range(nx):
        ks[0, i] = k1[i]
    for st in range(1, s):
        theta = (0.0, 0.0, 0.0)
        W = Omega
        for i in range(nx):
            xtmp[i] = x[i]
        for j in range(st):
            a = h * tb[1 + MAX_STAGES * st + j]
            if a != 0.0:
                theta = _la.axpy(a, (W3[j, 0], W3[j, 1], W3[j, 2]), theta)
                W = _la.axpy(a, (W3[MAX_STAGES + j, 0], W3[MAX_STAGES + j, 1], W3[MAX_STAGES + j, 2]), W)
                for i in range(nx):
                    xtmp[i] += a * ks[j, i]
        ts = t + tb[nb + MAX_STAGES + st] * h
        R_s = _la.matmul(R, exp_t(theta))
        a_s = stage(ts, R_s, W, xtmp, reference_law(ts, rp), cfg, cp, dp, ap, J, Jinv, ks[st], aux, th, d_extra,
                    R_s, W, not cfg.sampled, False)[3]
        K = dexpinv_t(theta, W)
        for i in range(3):
            W3[st, i] = K[i]
            W3[MAX_STAGES + st, i] = a_s[i]
    theta = (0.0, 0.0, 0.0)
    dW = (0.0, 0.0, 0.0)
    for j in range(s):
        b = h * tb[nb + j]
        theta = _la.axpy(b, (W3[j, 0], W3[j, 1], W3[j, 2]), theta)
        dW = _la.axpy(b, (W3[MAX_STAGES + j, 0], W3[MAX_STAGES + j, 1], W3[MAX_STAGES + j, 2]), dW)
        for i in range(nx):
            x[i] += b * ks[j, i]
    return _la.matmul(R, exp_t(theta)), _la.add(Omega, dW)


@jit_nogil
def run_chunk(y, t0, h, n_steps, step0, cfg, cp, rp, dp, ap, J, Jinv, d_extra, noise, meas, log, log_i,
              log_final, tau_hold, aux, metrics, prev, mon, ms, mm, mp, work, wstages):
    """Advance y by n_steps steps of h, numbered from step0 (t = t0 at step0).

    Returns (status, t, rows logged so far): status 0 ok, 1 diverged (y keeps the last finite
    state). tau_hold, aux, meas and prev carry the sampled torque, (dtau, d̄) of the law, the
    delayed measurements and the metrics' memory from chunk to chunk; mon is the monitor's memory and
    ms its settings (``monitor.MonitorSettings``); mm, mp the memories and parameters of the run's own
    in-loop metrics. work (WORK_ROWS × nx) and wstages (2 MAX_STAGES × 3) are scratch, held by the
    caller: every array here is ``borrowed`` (no reference counts in the loop), so none is allocated
    here."""
    nc = cfg.nc
    nx = nc + cfg.na
    y, noise, meas, log, tau_hold, aux = borrowed(y), borrowed(noise), borrowed(meas), borrowed(log), \
        borrowed(tau_hold), borrowed(aux)
    metrics, prev, mon, work, W3 = borrowed(metrics), borrowed(prev), borrowed(mon), borrowed(work), \
        borrowed(wstages)  # W3: a tableau's stages' dexpinv-corrected rates and dOmega/dt
    x, xtmp, k1, k2, k3, k4 = work[0], work[1], work[2], work[3], work[4], work[5]
    ks = work[6:]  # a tableau's stage slopes (tableau_step only)
    R = _la.mat_at(y, 0)
    Omega = _la.vec_at(y, 9)
    for r in range(WORK_ROWS):  # zero as a fresh chunk's slopes always were: the same numbers whatever the chunks
        for i in range(nx):
            work[r, i] = 0.0
    for r in range(2 * MAX_STAGES):
        for i in range(3):
            W3[r, i] = 0.0
    for i in range(nx):
        x[i] = y[12 + i]
    th = (tau_hold[0], tau_hold[1], tau_hold[2])
    t = t0
    # one iteration more than steps when the chunk's end is a log row (the run's last): it is logged,
    # not stepped, by the same code, so the law is compiled in no more often for it
    n_rows = 1 if log_final and (step0 + n_steps) % cfg.log_every == 0 else 0
    for k in range(n_steps + n_rows):
        step = step0 + k
        t = (step0 + k) * h  # from the step number: the same t whatever the chunks
        ref = reference_law(t, rp)
        sample = cfg.sampled != 0 and step % cfg.sample_every == 0
        R_c, W_c = R, Omega
        if sample:
            R_c, W_c = measure(R, Omega, step // cfg.sample_every, noise, cfg.delay, meas)
        final = k == n_steps
        tau, tau_a, d, a1 = stage(t, R, Omega, x, ref, cfg, cp, dp, ap, J, Jinv, k1, aux, th, d_extra, R_c, W_c,
                                  sample or not cfg.sampled, not final)
        if sample:
            th = tau
        if step % cfg.log_every == 0:
            log_row(log, log_i, t, R, Omega, ref, x, cfg, tau, tau_a, d, aux)
            log_i += 1
        if final:
            break
        accumulate(metrics, prev, tau, aux, h, t, error_angle_t(R, ref[0]), cfg, Omega)
        user_metrics(t, h, R, Omega, ref[0], tau, tau_a, d, mm, mp)
        if sample or not cfg.sampled:
            h_m, d_m = h, d
            if cfg.sampled:
                # at the samples, where the law's values are fresh, against the disturbance the held
                # torque meets, d at mid-period (the Euler-stepped differentiator's d̄ estimates it)
                h_m, d_m = cfg.T_ctrl, _la.add(disturbance(t + 0.5 * cfg.T_ctrl, R, Omega, dp), d_extra)
            monitor_law(t, h_m, R, Omega, ref, x, d_m, aux, mon, ms)
        if INTEGRATOR == 0:  # RKMK4 (the kernel's constant: the other branches are never compiled)
            # stages 2-4 in a loop: one call of stage, so the controller's law is compiled in once here,
            # not three times (the kernel's compile time); the arithmetic is that of the unrolled method
            K, a_s, kp = Omega, a1, k1
            K2 = K3 = K4 = a2 = a3 = a4 = Omega
            ref_s = ref
            for st in range(1, 4):
                c = h if st == 3 else 0.5 * h
                th_s = _la.scale(c, K)
                R_s = _la.matmul(R, exp_t(th_s))
                W_s = _la.axpy(c, a_s, Omega)
                for i in range(nx):
                    xtmp[i] = x[i] + c * kp[i]
                if st != 2:  # t + h/2 for stages 2 and 3, t + h for stage 4
                    ref_s = reference_law(t + c, rp)
                kp = work[2 + st]
                a_s = stage(t + c, R_s, W_s, xtmp, ref_s, cfg, cp, dp, ap, J, Jinv, kp, aux, th, d_extra, R_s, W_s,
                            not cfg.sampled, False)[3]
                K = dexpinv_t(th_s, W_s)
                if st == 1:
                    K2, a2 = K, a_s
                elif st == 2:
                    K3, a3 = K, a_s
                else:
                    K4, a4 = K, a_s
            theta = _la.scale(h / 6.0, _la.add(_la.add(Omega, K4), _la.scale(2.0, _la.add(K2, K3))))
            R = _la.matmul(R, exp_t(theta))
            Omega = _la.add(Omega, _la.scale(h / 6.0, _la.add(_la.add(a1, a4), _la.scale(2.0, _la.add(a2, a3)))))
            for i in range(nx):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        elif INTEGRATOR == 1:  # explicit Euler, R by the exponential map
            R = _la.matmul(R, exp_t(_la.scale(h, Omega)))
            Omega = _la.axpy(h, a1, Omega)
            for i in range(nx):
                x[i] += h * k1[i]
        else:  # an explicit RKMK tableau (``integrators``), its numbers the kernel's constant TABLEAU
            R, Omega = tableau_step(t, h, R, Omega, x, a1, k1, xtmp, ks, W3, rp, cfg, cp, dp, ap, J, Jinv, aux, th,
                                    d_extra, TABLEAU)
        bad = not (abs(Omega[0]) + abs(Omega[1]) + abs(Omega[2]) < cfg.omega_limit)
        for i in range(nx):
            if not math.isfinite(x[i]):
                bad = True
        if bad:
            for i in range(3):
                tau_hold[i] = th[i]
            return 1, t + h, log_i
        _la.store(y, 0, R)
        _la.store(y, 9, Omega)
        for i in range(nx):
            y[12 + i] = x[i]
    t_end = (step0 + n_steps) * h
    for i in range(3):
        tau_hold[i] = th[i]
    return 0, t_end, log_i
