"""Fixed-step simulation of the closed loop: plant (1), controller, reference and disturbance.

Integrators (fixed step; the differentiator's sign function stalls adaptive solvers):

- ``rk4``: classical Runge-Kutta on (Omega, controller state, rotor speeds) with R advanced by the Runge-Kutta-
  Munthe-Kaas scheme: stages R exp(hat θ_k), θ' = dexp⁻¹(Omega) truncated after the θ² term, and
  R ← R exp(hat θ), so R stays on SO(3) to round-off. Order 4.
- ``euler``: R ← R exp(h hat Omega), Omega and the controller state by explicit Euler. Order 1.

Control, two ways:

- ``continuous``: the controller's state is integrated with the plant at every stage (the paper's
  setting, the controller is part of the ODE);
- ``sampled``: every control period T (a whole number of steps) the controller reads the state,
  its torque is held over the period (zero-order hold) and its own state advances by one explicit
  Euler step of length T, as in a flight controller. Only here can the controller read noisy,
  biased, delayed measurements (``sensors``).

Between the controller and the plant sits an actuator model (``actuators``): ideal, per-axis
saturation, or a quadrotor X mixer with rotor limits and motor lag (rotor speeds are plant states).

Logs are decimated to ``log_interval``; the columns are ``COLUMNS``. The loop also accumulates, at
every step the metrics of ``LOOP_METRICS`` (largest step-to-step change of tau and of dtau/dt, total
variation of tau, effort, error angles, threshold crossings), so that no full-rate log is needed:
a sweep keeps one row per trial.
"""

from __future__ import annotations

import math

import numpy as np

from so3control import _la
from so3control._jit import jit
from so3control.actuators import applied_torque_t, rotor_speed_rates_t
from so3control.attitude_error import Psi_t, e_Omega_t, e_R_t
from so3control.controllers._dispatch import controller_t
from so3control.disturbances import disturbance_t
from so3control.exceptions import InputError, finite_array, positive
from so3control.plant import dOmega_t
from so3control.references import reference_t
from so3control.so3 import exp_t, rotation_angle_t

COLUMNS = (
    "t", "eR_x", "eR_y", "eR_z", "eOmega_x", "eOmega_y", "eOmega_z", "tau_x", "tau_y", "tau_z",
    "dtau_x", "dtau_y", "dtau_z", "d_x", "d_y", "d_z", "dhat_x", "dhat_y", "dhat_z", "psi",
)  # fmt: skip
METHODS = {"rk4": 0, "euler": 1}
CONTROL_MODES = ("continuous", "sampled")
LOOP_METRICS = (
    "max_dtau_jump",  # max over steps of max_i |dtau_i(t_k+1) − dtau_i(t_k)| [N·m/s]
    "max_tau_jump",  # max over steps of max_i |tau_i(t_k+1) − tau_i(t_k)| [N·m]
    "tau_total_variation",  # Σ_k |tau(t_k+1) − tau(t_k)| [N·m]
    "effort",  # ∫ |tau|² dt [N²·m²·s]
    "max_error_deg",  # max attitude error angle [deg]
    "error_sq_integral",  # ∫ θ² dt [deg²·s]
    "peak_error_after_onset_deg",  # max θ for t ≥ onset [deg]
    "last_above_threshold_before_onset",  # end of the last step with θ > threshold, t < onset [s]
    "last_above_threshold_after_onset",  # the same for t ≥ onset [s]
    "max_abs_tau",  # max over steps of max_i |tau_i| (commanded) [N·m]
    "max_rate",  # max |Omega| [rad/s]
)
DERIVED_METRICS = ("final_error_deg", "rms_error_deg", "settling_threshold_deg", "settling_time", "recovery_time",
                   "diverged_at")
METRIC_NAMES = LOOP_METRICS + DERIVED_METRICS  # the keys of SimulationResult.loop_metrics, in order
OMEGA_LIMIT = 1e4  # |Omega| [rad/s] beyond which a run is declared diverged

# -- compiled loop ----------------------------------------------------------------------------


@jit
def dexpinv_t(theta, Omega):
    """θ' for R = R0 exp(hat θ) with body rate Omega: Omega + ½ θ×Omega + (1/12) θ×(θ×Omega) + O(θ³)."""
    c1 = _la.cross(theta, Omega)
    return _la.add(Omega, _la.add(_la.scale(0.5, c1), _la.scale(1.0 / 12.0, _la.cross(theta, c1))))


@jit
def _stage(t, R, Omega, x, nc, ctrl_kind, cp, torque_state, ref_kind, rp, dist, series, d_extra, J, Jinv,
           act_kind, ap, dx, aux, tau_hold, sampled, alpha):
    """Closed-loop right-hand side at one stage. x = (controller state (nc), rotor speeds); dx gets
    dx/dt (zero for the controller's part when it is sampled). Returns (tau_cmd, tau_applied, d,
    dOmega)."""
    # x and dx are passed whole (the controller reads and writes only its first nc entries): no views
    R_d, W_d, dW_d, ddW_d = reference_t(ref_kind, rp, t)
    d = _la.add(disturbance_t(t, R, Omega, dist, series), d_extra)
    if sampled:
        tau = tau_hold
        for i in range(nc):
            dx[i] = 0.0
    else:
        if torque_state >= 0:  # the controller integrates its torque: tell it what the body receives
            _la.store(aux, 6, applied_torque_t(act_kind, ap, _la.vec_at(x, torque_state), x, nc))
        tau = _control(ctrl_kind, t, R, Omega, R_d, W_d, dW_d, ddW_d, x, cp, dx, aux, alpha)
    tau_a = applied_torque_t(act_kind, ap, tau, x, nc)
    rotor_speed_rates_t(act_kind, ap, tau, x, dx, nc)
    return tau, tau_a, d, dOmega_t(Omega, tau_a, d, J, Jinv)


@jit
def _control(ctrl_kind, t, R, Omega, R_d, W_d, dW_d, ddW_d, x, cp, dx, aux, alpha):
    """The controller on the normalised body J/alpha (``Controller``): torque, d̄ and dtau/dt × alpha."""
    for i in range(6, 9):
        aux[i] /= alpha
    tau = controller_t(ctrl_kind, t, R, Omega, R_d, W_d, dW_d, ddW_d, x, cp, dx, aux)
    for i in range(6):
        aux[i] *= alpha
    return _la.scale(alpha, tau)


@jit
def _measure(R, Omega, k_s, noise, delay, meas):
    """What the controller reads at control sample k_s: noisy, and delay samples old."""
    if noise.shape[0] > 0:
        R = _la.matmul(R, exp_t(_la.vec_at(noise[k_s], 0)))
        Omega = _la.add(Omega, _la.vec_at(noise[k_s], 3))
    if delay == 0:
        return R, Omega
    slot = k_s % (delay + 1)
    _la.store(meas[slot], 0, R)
    _la.store(meas[slot], 9, Omega)
    old = meas[(k_s - delay) % (delay + 1)] if k_s >= delay else meas[0]
    return _la.mat_at(old, 0), _la.vec_at(old, 9)


@jit
def _log_row(out, t, R, Omega, tau, d, aux, ref_kind, rp):
    R_d, W_d, dW_d, ddW_d = reference_t(ref_kind, rp, t)
    out[0] = t
    _la.store(out, 1, e_R_t(R, R_d))
    _la.store(out, 4, e_Omega_t(R, R_d, Omega, W_d))
    _la.store(out, 7, tau)
    for i in range(3):
        out[10 + i] = aux[i]  # dtau/dt
        out[16 + i] = aux[3 + i]  # d̄
    _la.store(out, 13, d)
    out[19] = Psi_t(R, R_d)


@jit
def _accumulate(metrics, prev, tau, aux, h, t, angle, mp, Omega):
    """Per-step metrics (LOOP_METRICS). prev holds last step's tau, dtau and a 'has previous' flag;
    mp = (disturbance onset [s], settling threshold [deg])."""
    if prev[6] > 0.0:
        jt = 0.0
        jd = 0.0
        tv = 0.0
        for i in range(3):
            dt_i = abs(tau[i] - prev[i])
            jt = max(jt, dt_i)
            tv += dt_i * dt_i
            jd = max(jd, abs(aux[i] - prev[3 + i]))
        metrics[0] = max(metrics[0], jd)  # NaN-free: max(x, NaN) keeps x
        metrics[1] = max(metrics[1], jt)
        metrics[2] += math.sqrt(tv)
    metrics[3] += h * _la.dot(tau, tau)
    for i in range(3):
        prev[i] = tau[i]
        prev[3 + i] = aux[i]
    prev[6] = 1.0
    deg = math.degrees(angle)
    metrics[4] = max(metrics[4], deg)
    metrics[5] += h * deg * deg
    after = t >= mp[0]
    if after:
        metrics[6] = max(metrics[6], deg)
    if deg > mp[1]:
        if after:
            metrics[8] = t + h
        else:
            metrics[7] = t + h
    metrics[9] = max(metrics[9], abs(tau[0]), abs(tau[1]), abs(tau[2]))
    metrics[10] = max(metrics[10], _la.norm(Omega))


@jit
def run_chunk(y, t0, h, n_steps, step0, method, sampled, sample_every, T_ctrl, ctrl_kind, cp, nc, torque_state,
              ref_kind, rp, dist, series, d_extra, J, Jinv, act_kind, ap, na, noise, delay, meas,
              log_every, log, log_i, log_final, tau_hold, aux, metrics, prev, mp):
    """Advance y = (R (9), Omega (3), controller state (nc), rotor speeds (na)) by n_steps steps of h.

    Steps are numbered from step0 (t = t0 at step0). Returns (status, t, rows logged so far):
    status 0 ok, 1 diverged (y keeps the last finite state). tau_hold, aux, meas and prev carry
    the sampled torque, (dtau, d̄, applied torque), the delayed measurements and the metrics'
    memory from chunk to chunk.
    """
    R = _la.mat_at(y, 0)
    Omega = _la.vec_at(y, 9)
    nx = nc + na
    x = y[12 : 12 + nx].copy()
    xtmp = np.empty(nx)
    k1 = np.zeros(nx)
    k2 = np.zeros(nx)
    k3 = np.zeros(nx)
    k4 = np.zeros(nx)
    th = (tau_hold[0], tau_hold[1], tau_hold[2])
    t = t0
    for k in range(n_steps):
        step = step0 + k
        t = t0 + k * h
        if sampled and step % sample_every == 0:
            R_m, W_m = _measure(R, Omega, step // sample_every, noise, delay, meas)
            R_d, W_d, dW_d, ddW_d = reference_t(ref_kind, rp, t)
            if torque_state >= 0:
                _la.store(aux, 6, applied_torque_t(act_kind, ap, _la.vec_at(x, torque_state), x, nc))
            th = _control(ctrl_kind, t, R_m, W_m, R_d, W_d, dW_d, ddW_d, x, cp, k1, aux, mp[2])
            for i in range(nc):
                x[i] += T_ctrl * k1[i]
        tau, tau_a, d, a1 = _stage(t, R, Omega, x, nc, ctrl_kind, cp, torque_state, ref_kind, rp, dist,
                                   series, d_extra, J, Jinv, act_kind, ap, k1, aux, th, sampled, mp[2])
        if step % log_every == 0:
            _log_row(log[log_i], t, R, Omega, tau, d, aux, ref_kind, rp)
            log_i += 1
        R_d, W_d, dW_d, ddW_d = reference_t(ref_kind, rp, t)
        _accumulate(metrics, prev, tau, aux, h, t, rotation_angle_t(_la.matTmul(R_d, R)), mp, Omega)
        if method == 0:  # RKMK4
            th2 = _la.scale(0.5 * h, Omega)
            R2 = _la.matmul(R, exp_t(th2))
            W2 = _la.axpy(0.5 * h, a1, Omega)
            for i in range(nx):
                xtmp[i] = x[i] + 0.5 * h * k1[i]
            _, _, _, a2 = _stage(t + 0.5 * h, R2, W2, xtmp, nc, ctrl_kind, cp, torque_state, ref_kind, rp,
                                 dist, series, d_extra, J, Jinv, act_kind, ap, k2, aux, th, sampled, mp[2])
            K2 = dexpinv_t(th2, W2)
            th3 = _la.scale(0.5 * h, K2)
            R3 = _la.matmul(R, exp_t(th3))
            W3 = _la.axpy(0.5 * h, a2, Omega)
            for i in range(nx):
                xtmp[i] = x[i] + 0.5 * h * k2[i]
            _, _, _, a3 = _stage(t + 0.5 * h, R3, W3, xtmp, nc, ctrl_kind, cp, torque_state, ref_kind, rp,
                                 dist, series, d_extra, J, Jinv, act_kind, ap, k3, aux, th, sampled, mp[2])
            K3 = dexpinv_t(th3, W3)
            th4 = _la.scale(h, K3)
            R4 = _la.matmul(R, exp_t(th4))
            W4 = _la.axpy(h, a3, Omega)
            for i in range(nx):
                xtmp[i] = x[i] + h * k3[i]
            _, _, _, a4 = _stage(t + h, R4, W4, xtmp, nc, ctrl_kind, cp, torque_state, ref_kind, rp,
                                 dist, series, d_extra, J, Jinv, act_kind, ap, k4, aux, th, sampled, mp[2])
            K4 = dexpinv_t(th4, W4)
            theta = _la.scale(h / 6.0, _la.add(_la.add(Omega, K4), _la.scale(2.0, _la.add(K2, K3))))
            R = _la.matmul(R, exp_t(theta))
            Omega = _la.add(Omega, _la.scale(h / 6.0, _la.add(_la.add(a1, a4), _la.scale(2.0, _la.add(a2, a3)))))
            for i in range(nx):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        else:  # explicit Euler, R by the exponential map
            R = _la.matmul(R, exp_t(_la.scale(h, Omega)))
            Omega = _la.axpy(h, a1, Omega)
            for i in range(nx):
                x[i] += h * k1[i]
        bad = not (abs(Omega[0]) + abs(Omega[1]) + abs(Omega[2]) < OMEGA_LIMIT)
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
    t_end = t0 + n_steps * h
    if log_final and (step0 + n_steps) % log_every == 0:
        if sampled and (step0 + n_steps) % sample_every == 0:
            R_m, W_m = _measure(R, Omega, (step0 + n_steps) // sample_every, noise, delay, meas)
            R_d, W_d, dW_d, ddW_d = reference_t(ref_kind, rp, t_end)
            if torque_state >= 0:
                _la.store(aux, 6, applied_torque_t(act_kind, ap, _la.vec_at(x, torque_state), x, nc))
            th = _control(ctrl_kind, t_end, R_m, W_m, R_d, W_d, dW_d, ddW_d, x, cp, k2, aux, mp[2])
        tau, _, d, _ = _stage(t_end, R, Omega, x, nc, ctrl_kind, cp, torque_state, ref_kind, rp, dist,
                              series, d_extra, J, Jinv, act_kind, ap, k1, aux, th, sampled, mp[2])
        _log_row(log[log_i], t_end, R, Omega, tau, d, aux, ref_kind, rp)
        log_i += 1
    for i in range(3):
        tau_hold[i] = th[i]
    return 0, t_end, log_i


# -- Python front -----------------------------------------------------------------------------


def _whole_steps(name: str, interval: float, dt: float) -> int:
    n = interval / dt
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise InputError(f"`{name}` = {interval:g} s is not a whole number of steps of dt = {dt:g} s "
                         f"({n:.6g} steps); choose a multiple of dt")
    return k


def simulate(controller, reference, disturbance=None, *, J, R0=None, Omega0=None, dt=1e-4,
             duration=20.0, method="rk4", control="continuous", control_rate=None,
             log_interval=1e-3, actuator=None, sensors=None, seed=0, settle_threshold_deg=None,
             chunk_steps=5000):
    """Simulate the closed loop and return a ``SimulationResult``.

    controller: a ``Controller`` (its own J is its model; ``J`` here is the plant's) [kg·m²].
    reference: a built-in reference or any object with ``evaluate(t)``.
    disturbance: built-in terms (one, a Sum, a list) and/or a callable d(t, R, Omega) -> (3,) [N·m].
    R0 (3, 3), Omega0 (3,) [rad/s]: initial state (identity, zero by default).
    dt [s], duration [s]: fixed step and length (rounded to whole steps); method: rk4 | euler.
    control: continuous | sampled, with control_rate [Hz] for sampled (1/rate a whole number of dt).
    log_interval [s]: a whole number of steps.
    actuator: ``actuators.TorqueSaturation``, ``actuators.QuadXMixer`` or None (ideal).
    sensors: ``sensors.Sensors`` (noise, bias, delay; sampled control only) or None (exact).
    seed: seed of the sensor noise.
    settle_threshold_deg: threshold of the in-loop settling and recovery times; default 2 % of the
    initial error angle, or 0.1° when the run starts within 5° of the reference.

    A controller that integrates its own torque (the paper's) is told the torque the actuator
    actually applies (``aux[6:9]``), so its differentiator sees only the disturbance, not the
    actuator's shortfall; every other controller is fed nothing but the measured state.
    """
    from so3control import disturbances as dist_mod
    from so3control import references as ref_mod
    from so3control.actuators import IdealActuator
    from so3control.exceptions import rotation_matrix, spd_matrix
    from so3control.results import DIVERGED, SUCCESS, SimulationResult
    from so3control.sensors import Sensors

    J = spd_matrix("J", J)
    dt = positive("dt", dt)
    duration = positive("duration", duration)
    if method not in METHODS:
        raise InputError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    if control not in CONTROL_MODES:
        raise InputError(f"`control` must be one of {', '.join(CONTROL_MODES)}, got {control!r}")
    R0 = np.eye(3) if R0 is None else rotation_matrix("R0", R0)
    Omega0 = np.zeros(3) if Omega0 is None else finite_array("Omega0", Omega0, (3,))
    n_steps = max(1, int(round(duration / dt)))
    log_every = _whole_steps("log_interval", positive("log_interval", log_interval), dt)
    sampled = control == "sampled"
    sample_every, T_ctrl = 1, dt
    if sampled:
        if control_rate is None:
            raise InputError("`control_rate` [Hz] is required with control = 'sampled'")
        T_ctrl = 1.0 / positive("control_rate", control_rate)
        sample_every = _whole_steps("control period (1/control_rate)", T_ctrl, dt)
        T_ctrl = sample_every * dt
    actuator = actuator or IdealActuator()
    sensors = sensors or Sensors()
    if not sensors.ideal and not sampled:
        raise InputError("sensor noise, bias and delay need `control = 'sampled'` with a control rate; "
                         "in continuous time the controller reads the exact state")

    user_d = None
    terms = disturbance
    if callable(disturbance) and not isinstance(disturbance, dist_mod.Term):
        user_d, terms = disturbance, None
    elif isinstance(disturbance, (list, tuple)):
        calls = [x for x in disturbance if callable(x) and not isinstance(x, dist_mod.Term)]
        if len(calls) > 1:
            raise InputError("`disturbance` may hold at most one user callable; sum them in one function")
        user_d = calls[0] if calls else None
        terms = [x for x in disturbance if not (callable(x) and not isinstance(x, dist_mod.Term))]
    table, series = dist_mod.pack(terms, n_steps * dt)
    packed = ref_mod.packed(reference)

    ref0 = reference.evaluate(0.0)
    nc, na = controller.state_size, actuator.state_size
    c0 = controller.initial_state(0.0, R0, Omega0, *ref0)
    y = np.concatenate([R0.reshape(9), Omega0, c0, actuator.initial_state(np.zeros(3))])
    cp = controller.params
    Jinv = np.linalg.inv(J)
    log = np.full((n_steps // log_every + 1, len(COLUMNS)), np.nan)
    tau_hold, aux = np.zeros(3), np.full(9, np.nan)
    metrics, prev = np.zeros(len(LOOP_METRICS)), np.zeros(7)
    noise = (sensors.noise_table(n_steps // sample_every + 1, T_ctrl, seed) if not sensors.ideal
             else np.zeros((0, 6)))
    meas = np.zeros((sensors.delay_periods + 1, 12))
    theta0 = math.degrees(rotation_angle_t(_la.mat(ref0[0].T @ R0)))
    if settle_threshold_deg is None:
        settle_threshold_deg = 0.02 * theta0 if theta0 > 5.0 else 0.1
    onsets = [term.onset for term in dist_mod.as_terms(terms)]
    onset = min(onsets) if onsets else math.inf
    mp = np.array([onset, positive("settle_threshold_deg", settle_threshold_deg), controller.alpha])
    d_extra = (0.0, 0.0, 0.0)

    if user_d is not None:
        chunk = 1
    elif packed is None:
        chunk = max(1, int(chunk_steps))
    else:
        chunk = n_steps
    status, t_end, log_i, step = SUCCESS, 0.0, 0, 0
    while step < n_steps:
        n = min(chunk, n_steps - step)
        t0 = step * dt
        if packed is None:
            kind, rp = ref_mod.TABLE, ref_mod.tabulate(reference, t0 + 0.5 * dt * np.arange(2 * n + 1))
        else:
            kind, rp = packed
        if user_d is not None:
            d_extra = tuple(float(v) for v in finite_array("disturbance(t, R, Omega)",
                                                           user_d(t0, y[:9].reshape(3, 3), y[9:12]), (3,)))
        status, t_end, log_i = run_chunk(
            y, t0, dt, n, step, METHODS[method], sampled, sample_every, T_ctrl, controller.kind, cp, nc,
            controller.torque_state_index, kind, rp, table, series, d_extra, _la.mat(J), _la.mat(Jinv),
            actuator.kind, actuator.pack(), na, noise, sensors.delay_periods, meas,
            log_every, log, log_i, step + n == n_steps, tau_hold, aux, metrics, prev, mp)
        if status != SUCCESS:
            break
        step += n
    message = "completed" if status == SUCCESS else f"diverged at t = {t_end:.6g} s"
    info = {"dt": dt, "duration": n_steps * dt, "steps": n_steps, "method": method, "control": control}
    if sampled:
        info["control_period"] = T_ctrl
    loop = dict(zip(LOOP_METRICS, metrics.tolist()))
    loop.update(_derived_metrics(metrics.tolist(), y, reference, t_end, step * dt if status else n_steps * dt,
                                 onset, float(mp[1]), dt, status != SUCCESS))
    return SimulationResult(COLUMNS, log[:log_i], status if status == SUCCESS else DIVERGED, message, loop, info,
                            final_R=y[:9].reshape(3, 3).copy(), final_Omega=y[9:12].copy(),
                            final_controller_state=y[12:12 + nc].copy())


def _derived_metrics(m, y, reference, t_end, span, onset, threshold, h, diverged) -> dict:
    """Settling, recovery, RMS and final error from the loop's accumulators (no log needed).

    settling_time: end of the last step above the threshold before the onset (the whole run without
    a disturbance), NaN if the error was not inside the band by the onset or at the end, or the run
    diverged. recovery_time: from the onset to the end of the last step above the threshold after
    it, NaN if not back inside the band at the end."""
    R_d = reference.evaluate(t_end)[0]
    final = math.degrees(rotation_angle_t(_la.mat(np.asarray(R_d).T @ y[:9].reshape(3, 3))))
    settled = final <= threshold and not diverged
    has_onset = math.isfinite(onset)
    if diverged:
        settling = math.nan
    elif has_onset:
        settling = m[7] if m[7] < onset - 0.5 * h else math.nan
    else:
        settling = m[7] if settled else math.nan
    return {
        "final_error_deg": final,
        "rms_error_deg": math.sqrt(m[5] / span) if span > 0 else math.nan,
        "settling_threshold_deg": threshold,
        "settling_time": settling,
        "recovery_time": max(0.0, m[8] - onset) if has_onset and settled else math.nan,
        "diverged_at": t_end if diverged else math.nan,
    }
