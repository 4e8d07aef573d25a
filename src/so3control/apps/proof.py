"""Theorem 1 measured: the monitor's results read back from a log, Levant's accuracy, the k_o grid.

The monitor itself runs in the compiled loop (``monitor``); this module holds what needs several
runs or a full log:

- ``times_from_log``: t₁, t₂, t₃ of a logged run recomputed from its columns (the monitor's check);
- ``levant_accuracy``: the steady error of d̄ against the step at which the differentiator is
  stepped, and its order, beside Levant's (2003) O(τ²) for the estimate of the first derivative
  (d̄ estimates d = dx1/dt − x2, the first derivative of x1 less the known input);
- ``reaching_grid``: the reaching times t₂, t₃ against k_o, with the exponents fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LEVANT_ORDER = 2.0  # Levant (2003): |d̄ − d| ≤ μ₁ L τ² for the second-order differentiator
STEADY_FROM = 15.0  # [s] the steady window of the paper's scenario: 5 s after the onset, to the end


def _last_above(t, x, tol, start, stop, h):
    """First time (from ``start``) after which x stays ≤ tol up to ``stop``, as the monitor: the end
    of the last sample above tol; 0 if none, NaN if the last sample before ``stop`` is above."""
    m = (t >= start - 1e-12) & (t < stop - 0.5 * h)
    above = np.nonzero(x[m] > tol)[0]
    if len(above) == 0:
        return 0.0
    i = above[-1]
    if i == m.sum() - 1:
        return math.nan
    return float(t[m][i] + h - start)


def times_from_log(result, window: str = "before"):
    """(t₁, t₂, t₃) [s] of a logged run of the paper's controller, from its log and the tolerances the
    monitor used (``result.info["monitor"]``); window "before" the onset or "after" it (counted from
    the onset). The log is sampled every log interval, so these agree with the monitor's within one."""
    tol = result.info["monitor"]
    t = result.t
    h = float(np.median(np.diff(t)))
    onset = result.disturbance_onset if result.disturbance_onset is not None else math.inf
    end = result.info["duration"]
    start, stop = (0.0, min(onset, end)) if window == "before" else (onset, end)
    d_err = np.linalg.norm(result.dhat - result.d, axis=1)
    s = np.linalg.norm(result.s, axis=1)
    x1 = np.linalg.norm(result.x1, axis=1)
    return tuple(_last_above(t, x, tol[k], start, stop, h) for x, k in ((d_err, "tol_d"), (s, "tol_s"), (x1, "tol_x1")))


def _order(steps, errors) -> float:
    """The slope of log(error) against log(step)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


@dataclass(frozen=True)
class LevantAccuracy:
    """Steady max |d̄ − d| [N·m] over t ≥ STEADY_FROM against the step, and the fitted orders."""

    periods: tuple[float, ...]  # sampled control: control periods T [s]
    sampled_error: tuple[float, ...]  # against d at the sample time
    sampled_error_mid: tuple[float, ...]  # against d at mid-period, t_k + T/2
    sampled_order: float
    sampled_order_mid: float
    steps: tuple[float, ...]  # continuous-time control: integration steps h [s]
    continuous_error: tuple[float, ...]
    continuous_order: float
    theory: float = LEVANT_ORDER


def _steady_error(res, terms=(), shift: float = 0.0) -> float:
    """max over t ≥ STEADY_FROM of |d̄(t) − d(t + shift)| (the disturbance ``terms`` evaluated at
    the shifted times when shift ≠ 0)."""
    m = res.t >= STEADY_FROM
    if shift == 0.0:
        d = res.d[m]
    else:
        d = np.array([sum(np.asarray(term(float(t)), float) for term in terms) for t in res.t[m] + shift])
    return float(np.linalg.norm(res.dhat[m] - d, axis=1).max())


def levant_accuracy(scenario, periods=(5e-4, 1e-3, 2e-3), steps=(1e-4, 2e-4, 4e-4), dt=1e-4,
                    progress=None) -> LevantAccuracy:
    """Run ``scenario`` (the paper's, `levant`) sampled at each control period T (integration step
    dt) and in continuous time at each step h; measure the steady error of d̄ and its order.

    In sampled control the law's state advances by one Euler step per period, so d̄ at t_k is the
    estimate of the disturbance over the coming hold, d(t_k + T/2) + O(T²): against d(t_k) the error
    has a first-order part ½ T |ḋ| from that half-period lead alone. Both are reported."""
    e_s, e_mid = [], []
    for T in periods:
        if progress:
            progress(f"  Levant's accuracy: sampled, T = {T:g} s")
        res = scenario.with_overrides({"simulation.control": "sampled", "simulation.control_rate_hz": 1.0 / T}).run(
            dt=dt, log_interval=T)
        e_s.append(_steady_error(res))
        e_mid.append(_steady_error(res, scenario.disturbance, 0.5 * T))
    e_c = []
    for h in steps:
        if progress:
            progress(f"  Levant's accuracy: continuous, h = {h:g} s")
        res = scenario.with_overrides({"simulation.control": "continuous"}).run(dt=h, log_interval=h)
        e_c.append(_steady_error(res))
    return LevantAccuracy(tuple(periods), tuple(e_s), tuple(e_mid), _order(periods, e_s), _order(periods, e_mid),
                          tuple(steps), tuple(e_c), _order(steps, e_c))


@dataclass(frozen=True)
class ReachingGrid:
    """Reaching times before the onset against k_o, and log-log slopes of t₂ and of t₃ − t₂."""

    k_o: tuple[float, ...]
    t2: tuple[float, ...]
    t3: tuple[float, ...]
    t2_exponent: float
    manifold_exponent: float  # slope of log(t₃ − t₂) against log k_o
    theory_manifold_exponent: float  # −b/a: on s = 0, dx1/dt = −sig(k_o x1, b/a) (31)


def reaching_grid(scenario, k_o=(2.0, 4.0, 8.0, 16.0), progress=None, **run) -> ReachingGrid:
    """t₂, t₃ of ``scenario`` for each k_o (keywords go to ``run``).

    Theory: after t₁, dV_o/dt = −k_o Σ ρ_i |s_i|^(ξ+1) (27), so the reaching time falls with k_o
    (but s(0) = sig(z, a/b) + k_o x1 grows with it); on s = 0, (31) gives dx1_i/dt = −sig(k_o x1_i,
    b/a), which reaches 0 in |x1_i(t₂)|^(1 − b/a) / ((1 − b/a) k_o^(b/a)): t₃ − t₂ ∝ k_o^(−b/a) for
    the same x1(t₂)."""
    t2, t3 = [], []
    for k in k_o:
        if progress:
            progress(f"  reaching times: k_o = {k:g}")
        res = scenario.with_overrides({"controller.gains.k_o": float(k)}).run(**run)
        t2.append(res.loop_metrics["proof_t2"])
        t3.append(res.loop_metrics["proof_t3"])
    g = scenario.controller.gains
    ok = [i for i in range(len(k_o)) if math.isfinite(t2[i]) and math.isfinite(t3[i]) and t3[i] > t2[i] and t2[i] > 0]
    ks = [k_o[i] for i in ok]
    e2 = _order(ks, [t2[i] for i in ok]) if len(ok) >= 2 else math.nan
    e3 = _order(ks, [t3[i] - t2[i] for i in ok]) if len(ok) >= 2 else math.nan
    return ReachingGrid(tuple(k_o), tuple(t2), tuple(t3), e2, e3, -g.b / g.a)
