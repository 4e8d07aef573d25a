"""Theorem 1's proof, checked while the loop runs: which step holds, from when, and by how much.

The paper proves Theorem 1 in steps that are measurable statements about a run (the step numbers
here are those of the issue, not of the paper, whose step 1 is the continuity of tau, dtau/dt):

1. the differentiator (15) estimates d in finite time t₁: |d̃| = |d̄ − d| → 0;
2. the states reach the manifold s = 0 of (16) in finite time t₂; V_o = Σ ½ s_i² + d̃_i² (28)
   decreases after t₁ ((27), (29));
3. on s = 0, x1 of (9) reaches 0 in finite time t₃ (31), and then Ψ decays exponentially,
   dΨ/dt ≤ −k2 Ψ with k2 = k1 λmin(J⁻¹)(2 − Ψ) ((33)-(34) as corrected in EQUATIONS.md:
   dΨ/dt = −k1 e_Rᵀ J⁻¹ e_R and |e_R|² = Ψ(2 − Ψ)).

``theorem1_monitor`` runs once per integration step inside the compiled loop (``_loop.run_chunk``,
after the first stage, so it sees the law's values at the step's own state) and keeps its memory in
a small array; no log is needed, so sweeps carry the results as columns. A controller opts in by
setting ``monitor_law`` and ``MONITOR`` (``controllers.base.Controller``); for every other one the
loop calls ``no_monitor``, which compiles to nothing.

What the monitor reads, in the law's units (the normalised body J/α of ``controllers.base``; on the
paper's body α = 1): d̄ from ``aux[3:6]``, s from ``aux[6:9]``, x1 from ``aux[9:12]`` (the law writes
them), the true d [N·m] of the plant divided by α, and Ψ from R and R_d. It is not given the law's
parameters: ``no_monitor`` is one compiled function shared by every controller, and numba's disk
cache of a function names the classes of all its signatures, so a user's ``Params`` class in its
signature would break loading it in a process that cannot import that class. What a monitor needs
of the gains comes in its settings (``MonitorSettings``, a class of this package).

"Stays below its tolerance to the end" is computed online as the end of the last step at which
the quantity was above it. Each quantity is followed in two windows: before the disturbance onset
(convergence; the window's end is the onset) and after it (re-convergence, times counted from the
onset). Without a disturbance the first window is the whole run. A time is NaN when the quantity is
above its tolerance at the window's end (never converged). The "time after t₁" accumulators are
reset at every step above the tolerance, so at the end they hold exactly the time after t₁.

Results (``RESULTS``, in ``loop_metrics`` with the prefix ``proof_``; ``_after_onset`` for the second
window, its times counted from the onset):

- ``t1``, ``t2``, ``t3`` [s]: the first time after which |d̃|, |s|, |x1| stay below tol_d, tol_s, tol_x1;
- ``first_d_exceed`` [s]: the first time |d̃| exceeds tol_d in the window (when step 1 fails);
  ``max_d_error`` [N·m, law units], ``max_s``, ``max_x1``: the largest |d̃|, |s|, |x1| in the window;
- ``V_o_increase_fraction``: the fraction of the time after t₁ in which V_o (28) rises from one step
  to the next while above its floor ½ tol_s² + tol_d²; ``psi_increase_fraction_after_t1`` and
  ``psi_increase_fraction_after_t3``: the same for Ψ (floor ``psi_floor``) after t₁ and after t₃;
- ``psi_rate`` [1/s]: the measured decay rate of Ψ after t₃, ln(Ψ(t₃)/Ψ(t_f))/(t_f − t₃) with t_f the
  last step at which Ψ is followed: Ψ > psi_floor and |e_R| ≥ x1_gain |x1| (the residual x1 of the
  integration changes dΨ/dt by under 0.1 % of the bound; ``RESIDUAL_RATIO``); ``psi_rate_bound``
  [1/s]: the mean of k2 over [t₃, t_f]; ``k2_min``: its least value there; ``psi_bound_excess``: the
  max over t in [t₃, t_f] of ln Ψ(t) − ln Ψ(t₃) + ∫ k2 dt, ≤ 0 (up to ``BOUND_SLACK``) when
  Ψ(t) ≤ Ψ(t₃) exp(−∫k2) holds at every step (34).

Tolerances (``Tolerances``, the ``[proof]`` section of a scenario) default to multiples of what the
fixed-step integration can resolve at the run's step dt (``default_tolerances``).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from so3control._jit import jit
from so3control.geometry import _la
from so3control.geometry.attitude_error import Psi_t
from so3control.validate import positive

# per-window block of the monitor's state (window 0: before the onset, 1: after it)
LAST_D, LAST_S, LAST_X = 0, 1, 2  # end of the last step above the tolerance (−1: none)
FIRST_D = 3  # start of the first step with |d̃| above tol_d (−1: none)
MAX_D, MAX_S, MAX_X = 4, 5, 6
VO_INC, PSI_INC_T1, PSI_INC_T3 = 7, 8, 9  # time [s] V_o, Ψ rose since the last exceedance
NEED_START = 10  # 1: the next step with Ψ > psi_floor starts the rate fit (t₃ candidate)
T0, LNPSI0 = 11, 12  # start of the rate fit and ln Ψ there
T_LAST, LNPSI_LAST, K2_INT_LAST = 13, 14, 15  # last step with Ψ > psi_floor, ln Ψ, ∫k2 to there
K2_INT, K2_MIN, EXCESS = 16, 17, 18  # ∫ k2 dt from T0, min k2, max ln Ψ − ln Ψ0 + ∫k2
BLOCK = 19
PREV_V, PREV_PSI, HAS_PREV = 2 * BLOCK, 2 * BLOCK + 1, 2 * BLOCK + 2  # last step's V_o and Ψ
STATE_SIZE = 2 * BLOCK + 3

MonitorSettings = namedtuple("MonitorSettings", (
    "alpha",  # the controller's normalisation: the law's d is the plant's d / α
    "tol_d",  # |d̄ − d| tolerance of step 1 [N·m, law units]
    "tol_s",  # |s| tolerance of step 2 [units of sig(z, a/b)]
    "tol_x1",  # |x1| tolerance of step 3 [N·m·s]
    "psi_floor",  # Ψ below which its decay is round-off
    "k2_gain",  # k1 λmin(J⁻¹) of the law's J: k2 = k2_gain (2 − Ψ)
    "x1_gain",  # RESIDUAL_RATIO λmax(J⁻¹) / (k1 λmin(J⁻¹)): the rate is followed while |e_R| ≥ x1_gain |x1|
    "onset",  # disturbance onset [s] (inf without disturbance)
))

NO_SETTINGS = MonitorSettings(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf)
# Off the manifold x1 = 0, dΨ/dt = −k1 e_Rᵀ J⁻¹ e_R + e_Rᵀ J⁻¹ x1 (from e_Omega = J⁻¹(x1 − k1 e_R)): the
# residual x1 that the integration leaves changes the rate by at most λmax(J⁻¹)|x1| / (k1 λmin(J⁻¹)|e_R|)
# relative to the bound. The rate is followed while that is below 1/RESIDUAL_RATIO.
RESIDUAL_RATIO = 1000.0
BOUND_SLACK = 0.01  # ln Ψ above Ψ(t₃) exp(−∫k2) counted as holding: the residual's 1e-3 and Ψ's round-off

WINDOW_RESULTS = (
    "t1", "t2", "t3", "first_d_exceed", "max_d_error", "max_s", "max_x1",
    "V_o_increase_fraction", "psi_increase_fraction_after_t1", "psi_increase_fraction_after_t3",
    "psi_rate", "psi_rate_bound", "k2_min", "psi_bound_excess",
)
RESULTS = WINDOW_RESULTS + tuple(f"{n}_after_onset" for n in WINDOW_RESULTS)
METRIC_NAMES = tuple(f"proof_{n}" for n in RESULTS)  # the keys in SimulationResult.loop_metrics


@jit
def no_monitor(t, h, R, Omega, ref, x, d, aux, m, ms):
    """The monitor of a controller without one: nothing (inlined away by the compiler)."""
    return 0


@jit
def _above(m, i_last, i_max, value, tol, te):
    """Track the last exceedance of tol (at te, the step's end) and the maximum; True if above."""
    if value > m[i_max]:
        m[i_max] = value
    if value > tol:
        m[i_last] = te
        return True
    return False


@jit
def theorem1_monitor(t, h, R, Omega, ref, x, d, aux, m, ms):
    """One step of the monitor (module docstring), at time t with step h; m is its state."""
    w = BLOCK if t >= ms.onset else 0
    te = t + h
    a = ms.alpha
    d_err = (aux[3] - d[0] / a, aux[4] - d[1] / a, aux[5] - d[2] / a)  # d̃ = d̄ − d (15)
    s = (aux[6], aux[7], aux[8])  # (16)
    x1 = (aux[9], aux[10], aux[11])  # (9)
    nd, ns, nx = _la.norm(d_err), _la.norm(s), _la.norm(x1)
    psi = Psi_t(R, ref[0])
    V = 0.5 * _la.dot(s, s) + _la.dot(d_err, d_err)  # (28)
    # step 1
    if _above(m, w + LAST_D, w + MAX_D, nd, ms.tol_d, te):
        if m[w + FIRST_D] < 0.0:
            m[w + FIRST_D] = t
        m[w + VO_INC] = 0.0
        m[w + PSI_INC_T1] = 0.0
    # step 2
    _above(m, w + LAST_S, w + MAX_S, ns, ms.tol_s, te)
    # step 3
    if _above(m, w + LAST_X, w + MAX_X, nx, ms.tol_x1, te):
        m[w + PSI_INC_T3] = 0.0
        m[w + NEED_START] = 1.0
    # the Lyapunov functions rise over the step from the previous one (above their floors)
    if m[HAS_PREV] > 0.0:
        if V > m[PREV_V] and V > 0.5 * ms.tol_s * ms.tol_s + ms.tol_d * ms.tol_d:
            m[w + VO_INC] += h
        if psi > m[PREV_PSI] and psi > ms.psi_floor:
            m[w + PSI_INC_T1] += h
            m[w + PSI_INC_T3] += h
    m[PREV_V] = V
    m[PREV_PSI] = psi
    m[HAS_PREV] = 1.0
    # step 3's rate: from the first step after t₃ (reset at each exceedance of tol_x1)
    k2 = ms.k2_gain * (2.0 - psi)
    followed = psi > ms.psi_floor and psi * (2.0 - psi) >= (ms.x1_gain * nx) ** 2  # |e_R|² = Ψ(2 − Ψ)
    if m[w + NEED_START] > 0.0:
        if nx <= ms.tol_x1 and followed:
            lp = math.log(psi)
            m[w + NEED_START] = 0.0
            m[w + T0] = t
            m[w + LNPSI0] = lp
            m[w + T_LAST] = t
            m[w + LNPSI_LAST] = lp
            m[w + K2_INT_LAST] = 0.0
            m[w + K2_MIN] = k2
            m[w + EXCESS] = 0.0
            m[w + K2_INT] = k2 * h  # ∫k2 to the end of this step (left rectangle)
    else:
        if followed:
            lp = math.log(psi)
            m[w + T_LAST] = t
            m[w + LNPSI_LAST] = lp
            m[w + K2_INT_LAST] = m[w + K2_INT]
            m[w + K2_MIN] = min(m[w + K2_MIN], k2)
            m[w + EXCESS] = max(m[w + EXCESS], lp - m[w + LNPSI0] + m[w + K2_INT])
        m[w + K2_INT] += k2 * h
    return 0


def initial_state() -> np.ndarray:
    """The monitor's memory at the start of a run."""
    m = np.zeros(STATE_SIZE)
    for w in (0, BLOCK):
        m[w + LAST_D] = m[w + LAST_S] = m[w + LAST_X] = m[w + FIRST_D] = -1.0
        m[w + MAX_D] = m[w + MAX_S] = m[w + MAX_X] = -1.0
        m[w + NEED_START] = 1.0
        m[w + T0] = math.nan
    return m


def results(m: np.ndarray, onset: float, t_end: float, h: float, diverged: bool) -> dict[str, float]:
    """The monitor's results (``RESULTS``, keys without the ``proof_`` prefix) from its memory.

    ``t_end`` is where the run stopped; a window the run did not reach (the second one without an
    onset before t_end) gives NaN everywhere."""
    out = {}
    windows = ((0, 0.0, min(onset, t_end), ""), (BLOCK, onset, t_end, "_after_onset"))
    for w, start, stop, suffix in windows:
        reached = stop - start > 0.5 * h and not diverged and math.isfinite(start)
        vals = dict.fromkeys(WINDOW_RESULTS, math.nan)
        if reached:
            def conv(i, w=w, start=start, stop=stop):  # first time after which it stays below: NaN if above at the end
                last = m[w + i]
                if last < 0.0:
                    return 0.0
                return last - start if last < stop - 0.5 * h else math.nan

            vals["t1"], vals["t2"], vals["t3"] = conv(LAST_D), conv(LAST_S), conv(LAST_X)
            vals["first_d_exceed"] = m[w + FIRST_D] - start if m[w + FIRST_D] >= 0.0 else math.nan
            for key, i in (("max_d_error", MAX_D), ("max_s", MAX_S), ("max_x1", MAX_X)):
                vals[key] = m[w + i] if m[w + i] >= 0.0 else math.nan
            for key, t_from, i in (("V_o_increase_fraction", vals["t1"], VO_INC),
                                   ("psi_increase_fraction_after_t1", vals["t1"], PSI_INC_T1),
                                   ("psi_increase_fraction_after_t3", vals["t3"], PSI_INC_T3)):
                span = stop - start - t_from
                vals[key] = m[w + i] / span if math.isfinite(t_from) and span > 0.5 * h else math.nan
            span = m[w + T_LAST] - m[w + T0]
            if math.isfinite(vals["t3"]) and m[w + NEED_START] == 0.0 and span > 0.5 * h:
                vals["psi_rate"] = (m[w + LNPSI0] - m[w + LNPSI_LAST]) / span
                vals["psi_rate_bound"] = m[w + K2_INT_LAST] / span
                vals["k2_min"] = m[w + K2_MIN]
                vals["psi_bound_excess"] = m[w + EXCESS]
        out.update({f"{k}{suffix}": float(v) for k, v in vals.items()})
    return out


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the three steps (the ``[proof]`` section of a scenario), in the law's units.

    tol_d [N·m]: |d̄ − d|; tol_s: |s| of (16); tol_x1 [N·m·s]: |x1| of (9); psi_floor: Ψ below which
    its decay is not followed (the round-off of Ψ = ½(3 − tr R_dᵀR) is about 3e-16). None: the
    default at the run's step (``default_tolerances``)."""

    tol_d: float | None = None
    tol_s: float | None = None
    tol_x1: float | None = None
    psi_floor: float | None = None

    def __post_init__(self):
        for name in ("tol_d", "tol_s", "tol_x1", "psi_floor"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, positive(f"proof.{name}", v))

    def resolved(self, dt: float, L: float = 1.0) -> Tolerances:
        """Every tolerance given: these, and the defaults at step dt [s] for the rest."""
        d = default_tolerances(dt, L)
        return Tolerances(*(getattr(d, k) if getattr(self, k) is None else getattr(self, k)
                            for k in ("tol_d", "tol_s", "tol_x1", "psi_floor")))


# The integration's resolution. The differentiator's sign function switches at most once per
# integration step (or control period T, sampled), so that step acts as Levant's sampling period τ:
# for the second-order differentiator (15), Levant (2003) bounds the steady errors by
# μ_i L τ^(3−i): |x̄1 − x1| ~ L τ³, |d̄ − d| ~ L τ², |e − ḋ| ~ L τ. Measured on the paper's scenario,
# `levant` preset, over t ≥ 15 s (tests/test_proof.py keeps these): |d̃| ≈ 1.9 L h² in continuous
# time (RK4, h = 1e-4 ... 1e-3 s), ≈ 14 L T² sampled (T = 0.5 ... 4 ms, against d at mid-period);
# |s| ≤ 1.4 L τ², |x1| ≤ 0.3 L τ². The defaults are these with a margin of 20 or more, so that a
# run that has converged as far as its step allows counts as converged, and one that has not
# (the printed gains: |d̃| ~ 0.1 N·m) never does.
TOL_D_GAIN = 300.0
TOL_S_GAIN = 100.0
TOL_X1_GAIN = 10.0
PSI_FLOOR = 1e-12


def default_tolerances(dt: float, L: float = 1.0) -> Tolerances:
    """Tolerances for a run whose differentiator is stepped at dt [s] (the integration step, or the
    control period when sampled) with its L [N·m/s²] (see above)."""
    Lh2 = L * dt * dt
    return Tolerances(TOL_D_GAIN * Lh2, TOL_S_GAIN * Lh2, TOL_X1_GAIN * Lh2, PSI_FLOOR)
