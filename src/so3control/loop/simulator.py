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

The loop is composed of the run's components (controller, reference, disturbance terms, actuator;
``_kernel``): each combination is compiled once, with its components inlined, and kept on disk.

Logs are decimated to ``log_interval``; the columns are ``COLUMNS`` (the whole state, the reference,
the errors, commanded and applied torque, the disturbance and its estimate, the paper's sliding
variables s and x1 where the controller has them), then the actuator's
state (``rotor_1`` ... ``rotor_4`` [rad/s] for a quadrotor mixer with motor lag). The loop also
accumulates, at every step, the metrics of ``LOOP_METRICS`` (largest step-to-step change of tau and
of dtau/dt, total variation of tau, effort, error angles, threshold crossings), so that no
full-rate log is needed: a sweep keeps one row per trial.
"""

from __future__ import annotations

import contextlib
import inspect
import math
import sys
import warnings

import numpy as np
from numba.core.errors import NumbaError

from so3control.components import disturbances as dist_mod
from so3control.components import integrators, monitor
from so3control.components import references as ref_mod
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.geometry.so3 import rotation_angle_t
from so3control.loop import metrics as metrics_mod
from so3control.loop._kernel import compile_error, kernel
from so3control.validate import finite_array, positive

COLUMNS = (
    "t", "q_w", "q_x", "q_y", "q_z", "Omega_x", "Omega_y", "Omega_z",  # attitude (quat_wxyz), body rate [rad/s]
    "qd_w", "qd_x", "qd_y", "qd_z", "Omegad_x", "Omegad_y", "Omegad_z",  # R_d (quat_wxyz), Omega_d [rad/s]
    "eR_x", "eR_y", "eR_z", "eOmega_x", "eOmega_y", "eOmega_z",  # e_R [-], e_Omega [rad/s] (2)
    "tau_x", "tau_y", "tau_z", "tau_applied_x", "tau_applied_y", "tau_applied_z",  # commanded, applied [N·m]
    "dtau_x", "dtau_y", "dtau_z", "d_x", "d_y", "d_z", "dhat_x", "dhat_y", "dhat_z",  # [N·m/s], d, d̄ [N·m]
    "psi",  # Ψ (4) [-]
    "s_x", "s_y", "s_z", "x1_x", "x1_y", "x1_z",  # s (16), x1 (9) of the paper's law, on its body J/α (NaN: none)
)  # fmt: skip
# the metrics of the loop's accumulators, in their order, those derived from them at the end of a
# run, and the Theorem 1 monitor's (NaN for a controller without it): ``metrics.REGISTRY``
LOOP_METRICS = metrics_mod.names(metrics_mod.LOOP)
DERIVED_METRICS = metrics_mod.names(metrics_mod.RUN)
PROOF_METRICS = metrics_mod.names(metrics_mod.PROOF)
assert PROOF_METRICS == monitor.METRIC_NAMES, "the registry lists the monitor's results in its order"
METRIC_NAMES = LOOP_METRICS + DERIVED_METRICS + PROOF_METRICS  # the keys of SimulationResult.loop_metrics, in order
LOG_CHUNK_STEPS = 100_000  # steps between the rows handed to a log_sink (the run goes on meanwhile)
OMEGA_LIMIT = 1e4  # |Omega| [rad/s] beyond which a run is declared diverged


# -- Python front -----------------------------------------------------------------------------


def run_budget(settings, sensors, disturbance, actuator=None) -> int:
    """``settings.check_budget`` with the sizes of what ``simulate`` allocates for this run: the
    log (``COLUMNS`` and the actuator's state), the delay buffer, the pre-drawn gust samples and
    sensor noise. Its memory [bytes], or an InputError before any work."""
    from so3control.loop.settings import check_budget

    t_end = settings.n_steps * settings.dt
    dt = settings.dt
    gust = 0
    for i, term in enumerate(dist_mod.as_terms(disturbance)):
        if isinstance(term, dist_mod.Impulse) and term.width < dt * (1 - 1e-9):
            # narrower than a step, the pulse falls between the integrator's stages or on several of them
            raise InputError(f"`disturbance[{i}].width` = {term.width:g} s is narrower than dt = {dt:g} s: the "
                             f"impulse would be missed or counted several times; give width ≥ dt (≥ 10 dt "
                             "resolves its area to a few %) or a smaller dt")
        if isinstance(term, dist_mod.Gust):  # Gust.samples: one sample per spacing from the onset, + 2
            if term.spacing < dt * (1 - 1e-9):
                raise InputError(f"`disturbance[{i}].cutoff_hz` = {term.cutoff:g} Hz needs the gust on a grid of "
                                 f"{term.spacing:.3g} s, finer than dt = {dt:g} s (the loop would alias it); give "
                                 f"cutoff_hz ≤ {1.0 / (20.0 * dt):.4g} Hz (1/(20 dt)) or a smaller dt")
            gust += max(2, math.ceil(max(t_end - term.onset, 0.0) / term.spacing) + 2)
    columns = len(COLUMNS) + (actuator.state_size if actuator is not None else 0)
    return check_budget(settings.n_steps, settings.log_rows, sensors.delay_periods, gust,
                        0 if sensors.ideal else settings.control_samples, log_columns=columns)


def _loop_config(k, settings, controller, actuator, sensors, onset: float, threshold_deg: float):
    """The loop's settings (``_loop_parts.LoopConfig``); its field types are part of the kernel's
    signature, so the run and ``_prime`` build it here alike."""
    sampled = settings.sampled
    return k.LoopConfig(sampled=int(sampled), sample_every=settings.sample_every if sampled else 1,
                        T_ctrl=settings.control_period if sampled else settings.dt, nc=controller.state_size,
                        na=actuator.state_size, torque_state=controller.torque_state_index, alpha=controller.alpha,
                        delay=sensors.delay_periods, log_every=settings.log_every, onset=onset,
                        theta_threshold=math.radians(threshold_deg), omega_limit=OMEGA_LIMIT)


def shared_compiled() -> bool:
    """Whether the compiled functions every loop shares (``SHARED``) are in the compile cache: when
    not, a pool's workers split them with ``simulate(prime=...)`` before their first runs."""
    from so3control._jit import on_disk
    from so3control.loop import _loop_parts as parts

    return on_disk(parts.log_row)


# The compiled functions every loop shares, called as the loop calls them, with the CPU seconds
# each takes to compile on an empty cache (2 cores, numba 0.68): ``_prime`` deals them out in shares
# of equal cost. (A call whose types differ from the loop's compiles a version the loop does not use:
# only time lost; tests/test_cache.py checks that a kernel compiled after priming compiles none of
# them again.)
SHARED = (
    ("actuator", 1.4), ("geometry", 1.4), ("reference", 1.2), ("log_row", 0.7), ("disturbance", 0.4),
    ("measure", 0.3), ("accumulate", 0.3),
)


def _prime(share, k, controller, actuator, sensors, settings, ref_law, rp, laws, dp, ap, J) -> None:
    """Compile share i of n of ``SHARED`` for this run's types (``simulate(prime=(i, n))``)."""
    from so3control.components.controllers.base import AUX_SIZE
    from so3control.components.plant import dOmega_t
    from so3control.geometry.attitude_error import error_angle_t
    from so3control.geometry.so3 import exp_t
    from so3control.loop import _loop_parts as parts

    ok = isinstance(share, tuple) and len(share) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                              for v in share)
    if not ok or not 0 <= share[0] < share[1]:
        raise InputError(f"`prime` must be (i, n) with whole numbers 0 ≤ i < n, got {share!r}")
    i, n = share
    loads = [0.0] * n
    mine = set()
    for name, cost in sorted(SHARED, key=lambda item: -item[1]):  # the costliest first, to the lightest share
        j = loads.index(min(loads))
        loads[j] += cost
        if j == i:
            mine.add(name)
    nc, na = controller.state_size, actuator.state_size
    cfg = _loop_config(k, settings, controller, actuator, sensors, math.inf, 0.1)
    eye = tuple(float(v) for v in np.eye(3).reshape(9))
    zero = (0.0, 0.0, 0.0)
    work = np.zeros((k.WORK_ROWS, nc + na))
    x, dx = work[0], work[2]
    aux = np.full(AUX_SIZE, np.nan)
    ref = ref_law(0.0, rp) if ref_law is not None and "reference" in mine else (eye, zero, zero, zero)
    J_t, Jinv_t = _la.mat(J), _la.mat(np.linalg.inv(J))
    if "actuator" in mine:
        type(actuator).applied_law(zero, x, nc, ap)
        type(actuator).rates_law(zero, x, dx, nc, ap)
    if "disturbance" in mine:
        for law, p in zip(laws, dp):
            law(0.0, eye, zero, p)
    if "log_row" in mine:
        parts.log_row(np.zeros((1, len(COLUMNS) + na)), 0, 0.0, eye, zero, ref, x, cfg, zero, zero, zero, aux)
    if "measure" in mine:
        parts.measure(eye, zero, 0, np.zeros((0, 6)), cfg.delay, np.zeros((cfg.delay + 1, 12)))
    if "accumulate" in mine:
        parts.accumulate(np.zeros(len(LOOP_METRICS)), np.zeros(7), zero, aux, 0.1, 0.0, 0.0, cfg, zero)
    if "geometry" in mine:
        error_angle_t(eye, ref[0])
        rotation_angle_t(eye)
        dOmega_t(zero, zero, zero, J_t, Jinv_t)
        exp_t(zero)
        parts.dexpinv_t(zero, zero)
        y = np.zeros(12 + nc + na)
        _la.store(y, 0, _la.mat_at(y, 0))
        _la.store(y, 9, _la.axpy(0.1, _la.vec_at(y, 9), zero))
        if type(controller).monitor_law is monitor.no_monitor:
            monitor.no_monitor(0.0, 0.1, eye, zero, ref, x, zero, aux, controller.monitor_state(),
                               controller.monitor_settings(None, math.inf, settings.dt))


def simulate(controller, reference, disturbance=None, *, J, R0=None, Omega0=None, dt=1e-4,
             duration=20.0, method="rk4", control="continuous", control_rate=None,
             log_interval=None, actuator=None, sensors=None, seed=0, settle_threshold_deg=None,
             chunk_steps=5000, proof=None, settings=None, metrics=(), log_sink=None, prime=None):
    """Simulate the closed loop and return a ``SimulationResult``.

    controller: a ``Controller`` (its own J is its model; ``J`` here is the plant's) [kg·m²].
    reference: a built-in or compiled reference, or any object with ``evaluate(t)`` (slow path).
    disturbance: built-in terms or compiled ``Disturbance`` terms (one, a Sum, a list) and/or one
    Python callable d(t, R, Omega) -> (3,) [N·m] (slow path: sampled once per step).
    R0 (3, 3), Omega0 (3,) [rad/s]: initial state (identity, zero by default).
    dt [s], duration [s]: fixed step and length (rounded to whole steps); method: the integrator,
    rk4 | euler | heun or a user's 'file.py:Class' (``integrators``).
    control: continuous | sampled, with control_rate [Hz] for sampled (1/rate a whole number of dt).
    log_interval [s]: a whole number of steps (default the shortest ≥ 1 ms, at most the run).
    settings: a ``settings.Settings`` already checked (a scenario's), in place of dt, duration,
    method, control, control_rate and log_interval, which are then not read.
    actuator: ``actuators.TorqueSaturation``, ``actuators.QuadXMixer`` or None (ideal).
    sensors: ``sensors.Sensors`` (noise, bias, delay; sampled control only) or None (exact).
    seed: seed of the sensor noise.
    settle_threshold_deg: threshold of the in-loop settling and recovery times; default 2 % of the
    initial error angle, or 0.1° when the run starts within 5° of the reference.
    proof: the tolerances of the monitor of Theorem 1 (``monitor.Tolerances``; default
    ``monitor.default_tolerances`` at the step, or at the control period when sampled), for a
    controller that has the monitor (``loop_metrics["proof_*"]``, NaN for the others).
    metrics: in-loop metrics of your own (``metrics.LoopMetric``), accumulated every step; their
    results join ``loop_metrics`` under their own names.
    log_sink: ``log_sink(columns, rows)`` is called with the log's new rows after every chunk of
    ``LOG_CHUNK_STEPS`` steps, while the run goes on (e.g. ``results.LogWriter``: the log written
    beside the loop, which releases the GIL); the result holds the whole log either way.
    prime: (i, n): run nothing, return None; compile (or load) the i-th of n shares of the compiled
    functions that every loop shares (``SHARED``), for this run's types, so that n processes on an
    empty compile cache split them instead of each compiling all (``compare.run_suite``).

    A controller that integrates its own torque (the paper's) is told the torque the actuator
    actually applies, so its differentiator sees only the disturbance, not the actuator's
    shortfall; every other controller is fed nothing but the measured state.
    """
    from so3control.components.actuators import Actuator, IdealActuator
    from so3control.components.controllers.base import AUX_SIZE, Controller
    from so3control.components.sensors import Sensors
    from so3control.loop.results import DIVERGED, SUCCESS, SimulationResult
    from so3control.loop.settings import Settings
    from so3control.validate import rotation_matrix, spd_matrix

    if not isinstance(controller, Controller):
        raise InputError(f"`controller` must be a so3control Controller, got {type(controller).__name__}")
    J = spd_matrix("J", J)
    if settings is None:
        settings = Settings.check(dt, duration, method, control, control_rate, log_interval)
    elif not isinstance(settings, Settings):
        raise InputError(f"`settings` must be a so3control.loop.settings.Settings (Settings.check(...)), "
                         f"got {type(settings).__name__}")
    dt, n_steps, log_every = settings.dt, settings.n_steps, settings.log_every
    sampled = settings.sampled
    sample_every = settings.sample_every if sampled else 1
    T_ctrl = settings.control_period if sampled else dt
    built_for = getattr(type(controller), "control_period", None)  # a compiled C law (export.sil)
    if built_for is not None and (not sampled or abs(built_for - T_ctrl) > 1e-9 * built_for):
        raise InputError(f"the controller's C law was built for a control period of {built_for:g} s, and this run "
                         + (f"samples at {T_ctrl:g} s" if sampled else "is in continuous time")
                         + "; build it for the run's rate (in a scenario: simulation.control = 'sampled', "
                         "control_rate_hz)")
    R0 = np.eye(3) if R0 is None else rotation_matrix("R0", R0)
    Omega0 = np.zeros(3) if Omega0 is None else finite_array("Omega0", Omega0, (3,))
    actuator = actuator or IdealActuator()
    if not isinstance(actuator, Actuator):
        raise InputError(f"`actuator` must be a so3control Actuator, got {type(actuator).__name__}")
    sensors = Sensors() if sensors is None else sensors
    if not isinstance(sensors, Sensors):
        raise InputError("`sensors` must be a so3control.components.sensors.Sensors or None, "
                         f"got {type(sensors).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise InputError(f"`seed` must be a whole number ≥ 0, got {seed!r}")
    if not sensors.ideal and not sampled:
        raise InputError("sensor noise, bias and delay need `control = 'sampled'` with a control rate; "
                         "in continuous time the controller reads the exact state")

    # the disturbance: built-in terms (one table), compiled user terms, at most one Python callable
    items = list(disturbance) if isinstance(disturbance, (list, tuple)) else [disturbance]
    calls = [x for x in items if callable(x) and not isinstance(x, dist_mod.Disturbance)]
    if len(calls) > 1:
        raise InputError("`disturbance` may hold at most one user callable; sum them in one function")
    user_d = calls[0] if calls else None
    terms = dist_mod.as_terms([x for x in items if x is not None and x not in calls])
    run_budget(settings, sensors, terms, actuator)
    builtin = [x for x in terms if isinstance(x, dist_mod.Term)]
    compiled = [x for x in terms if not isinstance(x, dist_mod.Term)]
    for term in compiled:
        if type(term).law is None:
            raise InputError(f"disturbance {type(term).__name__} has no compiled `law`; give one, or pass a "
                             "Python callable d(t, R, Omega)")
    # the built-in terms' table always, empty when there are none: a run without disturbance shares
    # the compiled loop of the runs with one (one kernel fewer to compile per controller)
    laws = [dist_mod.table_law] + [type(x).law for x in compiled]
    dp = tuple([dist_mod.pack(builtin, n_steps * dt)] + [x.params() for x in compiled])

    tabulated = not ref_mod.is_compiled(reference)
    ref_law = ref_mod.table_law if tabulated else type(reference).law
    rp = None if tabulated else reference.params()
    ap = actuator.params()
    integrator = integrators.resolve(settings.method)
    metrics = _check_metrics(metrics)
    mm = tuple(np.array(x.initial(), dtype=float).reshape(-1) for x in metrics)
    mp = tuple(x.params() for x in metrics)
    k = kernel(type(controller).law, ref_law, laws, type(actuator).applied_law, type(actuator).rates_law,
               (controller.params, rp, dp, ap, mp), type(controller).monitor_law, integrator,
               tuple(type(x).law for x in metrics))
    if prime is not None:
        _prime(prime, k, controller, actuator, sensors, settings, None if tabulated else ref_law, rp, laws, dp, ap, J)
        return None

    ref0 = reference.evaluate(0.0)
    if not tabulated:  # a compiled reference's R_d, checked where it starts (the table is checked as drawn)
        ref_mod.check_rotations("the reference's R_d", np.asarray(ref0[0], float).reshape(1, 3, 3), [0.0])
    nc, na = controller.state_size, actuator.state_size
    c0 = controller.initial_state(0.0, R0, Omega0, *ref0)
    y = np.concatenate([R0.reshape(9), Omega0, c0, actuator.initial_state(np.zeros(3))])
    log = np.full((n_steps // log_every + 1, len(COLUMNS) + na), np.nan)
    tau_hold, aux = np.zeros(3), np.full(AUX_SIZE, np.nan)
    acc, prev = np.zeros(len(LOOP_METRICS)), np.zeros(7)
    acc[6] = acc[11] = acc[12] = -1.0  # no step after the onset yet
    n_samples = n_steps // sample_every + 1
    noise = np.zeros((0, 6)) if sensors.ideal else np.asarray(sensors.noise_table(n_samples, T_ctrl, seed), float)
    if not sensors.ideal and (noise.shape != (n_samples, 6) or not np.all(np.isfinite(noise))):
        raise InputError(f"{type(sensors).__name__}.noise_table({n_samples}, T, seed) must return finite values of "
                         f"shape ({n_samples}, 6) (attitude noise [rad], gyro error [rad/s]), got shape {noise.shape}")
    meas = np.zeros((sensors.delay_periods + 1, 12))
    theta0 = math.degrees(rotation_angle_t(_la.mat(ref0[0].T @ R0)))
    if settle_threshold_deg is None:
        settle_threshold_deg = 0.02 * theta0 if theta0 > 5.0 else 0.1
    threshold = positive("settle_threshold_deg", settle_threshold_deg)
    onsets = [float(term.onset) for term in terms]
    onset = min(onsets) if onsets else math.inf
    cfg = _loop_config(k, settings, controller, actuator, sensors, onset, threshold)
    J_t, Jinv_t = _la.mat(J), _la.mat(np.linalg.inv(J))
    if proof is not None and not isinstance(proof, monitor.Tolerances):
        raise InputError(f"`proof` must be a so3control.components.monitor.Tolerances, got {type(proof).__name__}")
    mon, ms = controller.monitor_state(), controller.monitor_settings(proof, onset, T_ctrl)
    d_extra = (0.0, 0.0, 0.0)

    if user_d is not None:
        chunk = 1
    elif tabulated:
        chunk = max(1, int(chunk_steps))
    else:
        chunk = n_steps
    if log_sink is not None:
        chunk = min(chunk, LOG_CHUNK_STEPS)
    work, wstages = np.zeros((k.WORK_ROWS, nc + na)), np.zeros((2 * k.MAX_STAGES, 3))  # the loop's scratch
    columns = COLUMNS + tuple(f"rotor_{i + 1}" for i in range(na))
    status, t_end, log_i, step, sent = 0, 0.0, 0, 0, 0
    while step < n_steps:
        n = min(chunk, n_steps - step)
        t0 = step * dt
        if tabulated:
            rp = ref_mod.tabulate(reference, t0 + 0.5 * dt * np.arange(2 * n + 1))
        if user_d is not None:  # copies: the callable cannot reach the plant's state
            d_extra = tuple(float(v) for v in finite_array(
                "disturbance(t, R, Omega)", user_d(t0, y[:9].reshape(3, 3).copy(), y[9:12].copy()), (3,)))
        # the call that compiles the loop (or loads it): numba's warnings held until it succeeds
        compiling = hasattr(k.run_chunk, "overloads") and not k.run_chunk.overloads
        held = warnings.catch_warnings(record=True) if compiling else contextlib.nullcontext([])
        try:
            with held as caught:
                status, t_end, log_i = k.run_chunk(y, t0, dt, n, step, cfg, controller.params, rp, dp, ap,
                                                   J_t, Jinv_t, d_extra, noise, meas, log, log_i, step + n == n_steps,
                                                   tau_hold, aux, acc, prev, mon, ms, mm, mp, work, wstages)
        except NumbaError as e:  # a user's law numba cannot type is the input's fault: one line, its warnings dropped
            error = compile_error(k, e)
            if error is None:
                for w in caught:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
                raise
            raise error from None
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        last = status != 0 or step + n == n_steps
        if log_sink is not None and log_i > sent and (last or (log_i - sent) * log_every >= LOG_CHUNK_STEPS):
            log_sink(columns, log[sent:log_i])  # in batches of LOG_CHUNK_STEPS steps, whatever the chunks
            sent = log_i
        if status != 0:
            break
        step += n
    diverged = status != 0
    message = "completed" if not diverged else f"diverged at t = {t_end:.6g} s"
    info = {"dt": dt, "duration": n_steps * dt, "steps": n_steps, "method": settings.method,
            "control": settings.control, "kernel": k.__name__}
    if sampled:
        info["control_period"] = T_ctrl
    info["components"] = {
        "controller": f"{_component(controller)} (preset {controller.preset})",
        "reference": _component(reference),
        "disturbance": [_component(x) for x in builtin + compiled] + ([_component(user_d)] if user_d else []),
        "actuator": _component(actuator), "sensors": _component(sensors) + (" (ideal)" if sensors.ideal else ""),
        "integrator": settings.method, "metrics": [_component(x) for x in metrics]}
    # the run's own in-loop metrics, name → unit: what a report and `run`'s summary line show beside the built-ins
    info["own_metrics"] = {n: u for x in metrics for n, u in zip(x.names(), x.units())}
    if controller.MONITOR:  # the monitor's tolerances and the rate bound's gain, for the report and the figure
        info["monitor"] = {k_: v for k_, v in ms._asdict().items() if k_ not in ("alpha", "onset")}
    m = acc.tolist()
    loop = dict(zip(LOOP_METRICS, m))
    loop["max_error_deg"] = math.degrees(m[4])
    loop["peak_error_after_onset_deg"] = math.degrees(m[6]) if m[6] >= 0.0 else math.nan
    for i in (11, 12):
        if m[i] < 0.0:
            loop[LOOP_METRICS[i]] = math.nan
    loop["error_sq_integral"] = m[5] * (180.0 / math.pi) ** 2
    loop.update(_derived_metrics(m, y, reference, t_end, t_end if diverged else n_steps * dt, onset, threshold,
                                 dt, diverged))
    proof_results = controller.monitor_results(mon, onset, t_end, dt, diverged) if controller.MONITOR else {}
    loop.update({name: math.nan for name in PROOF_METRICS})
    loop.update({f"proof_{k_}": v for k_, v in proof_results.items()})
    for x, mem in zip(metrics, mm):
        loop.update(x.results(mem, t_end))
    return SimulationResult(columns, log[:log_i], DIVERGED if diverged else SUCCESS, message, loop, info,
                            final_R=y[:9].reshape(3, 3).copy(), final_Omega=y[9:12].copy(),
                            final_controller_state=y[12:12 + nc].copy(),
                            disturbance_onset=onset if math.isfinite(onset) else None)


def _component(obj) -> str:
    """What ran in a slot, for ``metrics.json``: a built-in's class name (a controller's registry
    name), a user's as ``file.py:Class`` or ``module:Class`` (a Python function: its own name)."""
    cls = obj if inspect.isfunction(obj) else type(obj)
    module, name = cls.__module__ or "", cls.__qualname__
    if module.split(".")[0] == "so3control":
        registered = getattr(cls, "name", None)
        return registered if isinstance(registered, str) else name
    file = getattr(sys.modules.get(module), "__file__", None)
    return f"{file}:{name}" if file else f"{module}:{name}"


def _check_metrics(metrics) -> tuple:
    """The run's own in-loop metrics, checked: ``metrics.LoopMetric`` instances whose names are new."""
    items = tuple(metrics) if isinstance(metrics, (list, tuple)) else (metrics,)
    seen = set(METRIC_NAMES) | set(metrics_mod.REGISTRY)
    for x in items:
        if not isinstance(x, metrics_mod.LoopMetric):
            raise InputError(f"`metrics` must hold so3control.loop.metrics.LoopMetric objects, got {type(x).__name__}")
        names = tuple(x.names())
        if not names or any(not isinstance(n, str) or not n for n in names):
            raise InputError(f"{type(x).__name__}.names() must give its results' names (strings), got {names!r}")
        clash = [n for n in names if n in seen]
        if clash:
            raise InputError(f"{type(x).__name__}: the metric name {clash[0]!r} is taken (a built-in metric or "
                             "another of this run's); give it another name")
        seen.update(names)
        if len(np.asarray(x.initial(), float).reshape(-1)) != x.size():
            raise InputError(f"{type(x).__name__}.initial() must give size() = {x.size()} numbers")
    return items


def _derived_metrics(m, y, reference, t_end, span, onset, threshold, h, diverged) -> dict:
    """Settling, recovery, RMS and final error from the loop's accumulators (no log needed).

    settling_time: the end of the last step above the threshold within the settling window, NaN
    if the error is not inside the band at the end of the window or the run diverged. The window
    is the run before the disturbance onset; the whole run when there is no disturbance, when it
    acts from the start (onset ≤ 0), or when the run ends before the onset. recovery_time: from an
    onset after the start to the end of the last step above the threshold after it, NaN if not
    back inside the band at the end (or no step after the onset)."""
    R_d = reference.evaluate(t_end)[0]
    final = math.degrees(rotation_angle_t(_la.mat(np.asarray(R_d).T @ y[:9].reshape(3, 3))))
    settled = final <= threshold and not diverged
    reached_onset = math.isfinite(onset) and span > onset
    if diverged:
        settling = math.nan
    elif onset <= 0.0:  # disturbed from the start: every step counts as "after the onset"
        settling = m[8] if settled else math.nan
    elif reached_onset:
        settling = m[7] if m[7] < onset - 0.5 * h else math.nan  # m[7] = onset: above the band at the onset
    else:
        settling = m[7] if settled else math.nan
    return {
        "final_error_deg": final,
        "rms_error_deg": math.degrees(math.sqrt(m[5] / span)) if span > 0 else math.nan,
        "settling_threshold_deg": threshold,
        "settling_time": settling,
        "recovery_time": max(0.0, m[8] - onset) if 0.0 < onset and reached_onset and settled else math.nan,
        "diverged_at": t_end if diverged else math.nan,
        "chattering_index": m[2] / span if span > 0 else math.nan,
        "max_dtau_dt": m[1] / h,
    }
