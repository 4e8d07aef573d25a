"""Performance metrics: the one registry of every metric the package reports, and documented
pure functions of logged signals.

``REGISTRY`` defines each metric once (name, unit, label, meaning, and where it is computed), and
every command reads it: ``run`` and ``simulate`` (``SimulationResult.loop_metrics`` and
``summary()``), ``compare`` (its columns), ``sweep`` (a column per run metric), ``tune`` (any of them
as an objective or constraint) and ``fly`` (a flight's metrics). Where a metric is computed:

- ``LOOP``: accumulated inside the compiled loop at every integration step (``simulator``), no log needed;
- ``RUN``: derived from those accumulators at the end of a run (``simulator``);
- ``PROOF``: the Theorem 1 monitor's results (``monitor``), NaN for a controller without it;
- ``LOG``: from the decimated log (``log_metrics``; a sweep keeps no log and has none of them);
- ``FLIGHT``: of a RotorPy flight (``flight.run.measure``), after its start-up.

Signals are numpy arrays on a common time grid ``t`` [s] (n,), vectors shaped (n, 3). Angles are
the attitude error angle θ [deg] with Ψ = 1 − cos θ (eq. 4). A window ``(t0, t1)`` selects
t0 ≤ t ≤ t1 (None: all). Every function returns NaN when its window is empty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from so3control._jit import jit
from so3control.components import monitor
from so3control.geometry.attitude_error import error_angle_t

LOOP, RUN, PROOF, LOG, FLIGHT = "loop", "run", "proof", "log", "flight"
ESTIMATE_DELAY = 2.0  # [s] after the onset before the estimate's settled error is scored (claim 4: onset + 2 s)


@dataclass(frozen=True)
class Metric:
    """One metric: its key, SI unit ("-": none), a short label for tables, what it measures, and
    where it is computed (``LOOP``, ``RUN``, ``PROOF``, ``LOG``, ``FLIGHT``)."""

    name: str
    unit: str
    label: str
    meaning: str
    where: str

    @property
    def header(self) -> str:
        """``label [unit]`` (the label alone without a unit)."""
        return f"{self.label} [{self.unit}]" if self.unit not in ("", "-") else self.label


_M = Metric
_PROOF_UNITS = {  # the monitor's results (``monitor.WINDOW_RESULTS``): unit, meaning
    "t1": ("s", "first time after which |d̄ − d| stays below tol_d (step 1)"),
    "t2": ("s", "first time after which |s| of (16) stays below tol_s (step 2)"),
    "t3": ("s", "first time after which |x1| of (9) stays below tol_x1 (step 3)"),
    "first_d_exceed": ("s", "first time |d̄ − d| exceeds tol_d"),
    "max_d_error": ("N·m", "largest |d̄ − d|, in the law's units (J/α)"),
    "max_s": ("-", "largest |s| of (16)"),
    "max_x1": ("N·m·s", "largest |x1| of (9)"),
    "V_o_increase_fraction": ("-", "fraction of the time after t₁ in which V_o of (28) rises"),
    "psi_increase_fraction_after_t1": ("-", "fraction of the time after t₁ in which Ψ rises"),
    "psi_increase_fraction_after_t3": ("-", "fraction of the time after t₃ in which Ψ rises"),
    "psi_rate": ("1/s", "measured exponential decay rate of Ψ after t₃"),
    "psi_rate_bound": ("1/s", "mean of the bound k2 = k1 λmin(J⁻¹)(2 − Ψ) over the same time"),
    "k2_min": ("1/s", "least k2 over the same time"),
    "psi_bound_excess": ("-", "max of ln Ψ(t) − ln Ψ(t₃) + ∫k2 dt: ≤ 0 when (34) holds at every step"),
}
_PROOF = tuple(
    _M(f"proof_{n}{w}", _PROOF_UNITS[n][0], f"{n}{w}", _PROOF_UNITS[n][1]
       + (", after the onset (times from the onset)" if w else ", before the onset (the whole run without one)"),
       PROOF)
    for w in ("", "_after_onset") for n in monitor.WINDOW_RESULTS)
_METRICS = (
    # LOOP: in the order the compiled loop accumulates them (``_loop_parts``)
    _M("max_dtau_jump", "N·m/s", "max step change of dτ/dt", "max over steps of max_i |dτ_i(t_k+1) − dτ_i(t_k)|", LOOP),
    _M("max_tau_jump", "N·m", "max step change of τ", "max over steps of max_i |τ_i(t_k+1) − τ_i(t_k)|", LOOP),
    _M("tau_total_variation", "N·m", "total variation of τ", "Σ_k ‖τ(t_k+1) − τ(t_k)‖ over every step", LOOP),
    _M("effort", "N²·m²·s", "effort", "∫‖τ‖² dt of the commanded torque", LOOP),
    _M("max_error_deg", "°", "max error", "largest attitude error angle", LOOP),
    _M("error_sq_integral", "deg²·s", "∫θ² dt", "integral of the squared error angle", LOOP),
    _M("peak_error_after_onset_deg", "°", "peak error after the onset",
       "largest error angle after the disturbance onset (NaN: no step after it)", LOOP),
    _M("last_above_threshold_before_onset", "s", "last time above the band before the onset",
       "end of the last step with θ above the settling threshold, before the onset", LOOP),
    _M("last_above_threshold_after_onset", "s", "last time above the band after the onset",
       "end of the last step with θ above the settling threshold, after the onset", LOOP),
    _M("max_abs_tau", "N·m", "max |τ_i|", "largest component of the commanded torque", LOOP),
    _M("max_rate", "rad/s", "max ‖Ω‖", "largest body rate", LOOP),
    _M("max_dtau_jump_after_onset", "N·m/s", "max step change of dτ/dt after the onset",
       "max_dtau_jump over the steps after the disturbance onset (NaN: no step after it)", LOOP),
    _M("max_tau_jump_after_onset", "N·m", "max step change of τ after the onset",
       "max_tau_jump over the steps after the disturbance onset (NaN: no step after it)", LOOP),
    # RUN: from the accumulators, at the end of a run
    _M("final_error_deg", "°", "final error", "error angle at the end", RUN),
    _M("rms_error_deg", "°", "RMS error", "RMS error angle over the run (over the time reached if it diverged)", RUN),
    _M("settling_threshold_deg", "°", "settling threshold",
       "the settling band: 2 % of the initial error (0.1° from within 5°)", RUN),
    _M("settling_time", "s", "settling time",
       "time until the error stays inside the settling band, before the onset (NaN: never)", RUN),
    _M("recovery_time", "s", "recovery time",
       "time after the onset until the error is back inside the settling band (NaN: never)", RUN),
    _M("diverged_at", "s", "diverged at", "time of divergence (NaN: none)", RUN),
    _M("chattering_index", "N·m/s", "chattering index",
       "total variation of τ per second, every step (tau_total_variation / time reached)", RUN),
    _M("max_dtau_dt", "N·m/s", "max |Δτ|/Δt",
       "largest max_i |Δτ_i|/Δt between integration steps (∝ 1/dt for a discontinuous τ)", RUN),
    *_PROOF,
    # LOG: from the decimated log
    _M("initial_error_deg", "°", "initial error", "error angle at t = 0", LOG),
    _M("chattering_index_log", "N·m/s", "chattering index (log)",
       "total variation of τ per second over the logged samples (a lower bound of chattering_index)", LOG),
    _M("max_abs_dtau", "N·m/s", "max ‖dτ/dt‖", "largest ‖dτ/dt‖ of the law's own derivative, logged samples", LOG),
    _M("max_error_before_onset_deg", "°", "max error before the onset", "largest error angle before the onset", LOG),
    _M("rms_error_after_onset_deg", "°", "RMS error after the onset", "RMS error angle after the onset", LOG),
    _M("dhat_error_rms", "N·m", "RMS of d̄ − d",
       "RMS of d̄ − d after the onset (a flight: after the start-up), where the controller estimates d", LOG),
    _M("dhat_error_rms_settled", "N·m", "settled RMS of d̄ − d",
       f"RMS of d̄ − d from {ESTIMATE_DELAY:g} s after the onset (the estimate settled)", LOG),
    _M("dhat_error_ratio", "-", "d̄ error ratio",
       "dhat_error_rms_settled / RMS(d) over the same window (claim 4's measure)", LOG),
    _M("rotor_saturation_fraction", "-", "rotor saturation fraction",
       "share of the logged commanded torques a quadrotor mixer cannot give without clipping a rotor "
       "(0 for other actuators)", LOG),
    # FLIGHT: a RotorPy flight, after its start-up
    _M("position_rms_mm", "mm", "position RMS", "RMS of |x − x_ref| after the start-up", FLIGHT),
    _M("position_peak_mm", "mm", "position peak", "largest |x − x_ref| after the start-up", FLIGHT),
    _M("attitude_rms_deg", "°", "attitude RMS",
       "RMS of the angle between R and the position loop's R_d after the start-up", FLIGHT),
    _M("attitude_peak_deg", "°", "attitude peak", "largest such angle after the start-up", FLIGHT),
    _M("saturation_time_s", "s", "saturation time",
       "time any rotor is commanded outside [rotor_speed_min, rotor_speed_max]", FLIGHT),
    _M("disturbance_rms", "N·m", "RMS of d", "RMS of the true disturbance torque d after the start-up", FLIGHT),
    _M("wall_time_s", "s", "wall time", "wall-clock time of the flight (RotorPy is pure Python)", FLIGHT),
)
REGISTRY: dict[str, Metric] = {m.name: m for m in _METRICS}


class LoopMetric:
    """An in-loop metric of your own (or a built-in one), accumulated at every integration step inside
    the compiled loop, so sweeps and tunings, which keep no log, have it too.

    A subclass gives a compiled ``law(t, h, R, Omega, R_d, tau, tau_applied, d, m, p)`` that updates
    its memory ``m`` (a float array of ``size()`` entries, ``initial()`` at the start) from the step
    [t, t + h]: R, R_d row-major 9-tuples (body to inertial), Omega [rad/s], tau (commanded) and
    tau_applied [N·m], d [N·m] 3-tuples; ``params()`` gives ``p``; ``names()`` and ``units()`` the keys
    its ``results(m, duration)`` adds to ``loop_metrics`` (by default m itself, entry by entry). In a
    scenario file: ``[[metric]] type = "my_metrics.py:Class"`` (or a built-in ``TYPE``), its other
    keys its constructor's arguments."""

    SLOT = "metrics"  # a plugin's entry-point group: so3control.metrics

    TYPE = ""
    law = None

    def names(self) -> tuple[str, ...]:
        raise NotImplementedError

    def units(self) -> tuple[str, ...]:
        return ("-",) * len(self.names())

    def size(self) -> int:
        return len(self.names())

    def initial(self) -> np.ndarray:
        return np.zeros(self.size())

    def params(self):
        return 0.0

    def results(self, m: np.ndarray, duration: float) -> dict:
        return {k: float(v) for k, v in zip(self.names(), m)}


@jit
def time_above_law(t, h, R, Omega, R_d, tau, tau_applied, d, m, p):
    """TimeAbove's law: m[0] += h while the error angle is above p [rad]."""
    if error_angle_t(R, R_d) > p:
        m[0] += h


class TimeAbove(LoopMetric):
    """The time [s] the attitude error spends above ``threshold_deg``, summed over the run
    (``[[metric]] type = "time_above", threshold_deg = 5.0``; key ``time_above_<threshold>_deg``)."""

    TYPE = "time_above"
    KEYS = frozenset({"type", "threshold_deg", "name"})
    law = time_above_law

    def __init__(self, threshold_deg: float, name: str | None = None):
        from so3control.validate import positive

        self.threshold_deg = positive("metric.threshold_deg", threshold_deg)
        self.name = name or f"time_above_{self.threshold_deg:g}_deg"

    @classmethod
    def from_table(cls, sec: dict, where: str) -> TimeAbove:
        if "threshold_deg" not in sec:
            from so3control.exceptions import InputError

            raise InputError(f"`{where}.threshold_deg` [deg] is required with type = 'time_above'")
        return cls(sec["threshold_deg"], sec.get("name"))

    def names(self):
        return (self.name,)

    def units(self):
        return ("s",)

    def params(self):
        return math.radians(self.threshold_deg)


def names(*where: str) -> tuple[str, ...]:
    """The metrics computed in ``where`` (``LOOP``, ...), in the registry's order."""
    return tuple(m.name for m in _METRICS if m.where in where)


def select(keys) -> tuple[Metric, ...]:
    """The registry's entries for ``keys``, in that order (a ``KeyError`` names an unknown one)."""
    return tuple(REGISTRY[k] for k in keys)


def _window(t, window):
    if window is None:
        return np.ones(len(t), dtype=bool)
    lo, hi = window
    m = np.ones(len(t), dtype=bool)
    if lo is not None:
        m &= t >= lo
    if hi is not None:
        m &= t <= hi
    return m


def error_angle_deg(psi) -> np.ndarray:
    """θ [deg] from Ψ = 1 − cos θ, Ψ in [0, 2]."""
    return np.degrees(np.arccos(np.clip(1.0 - np.asarray(psi, float), -1.0, 1.0)))


def rms(t, x, window=None) -> float:
    """Root mean square of x over the window (samples weighted equally; x (n,) or (n, k) by norm)."""
    x = np.asarray(x, float)
    m = _window(t, window)
    if not m.any():
        return float("nan")
    v = x[m] if x.ndim == 1 else np.linalg.norm(x[m], axis=1)
    return float(np.sqrt(np.mean(v**2)))


def max_abs(t, x, window=None) -> float:
    """max ‖x‖ over the window (norm per sample for vectors)."""
    x = np.asarray(x, float)
    m = _window(t, window)
    if not m.any():
        return float("nan")
    v = np.abs(x[m]) if x.ndim == 1 else np.linalg.norm(x[m], axis=1)
    return float(np.nanmax(v))


def settling_time(t, angle, threshold, t_start=None) -> float:
    """First time from which the angle stays ≤ threshold until the end (NaN if it never does).

    With ``t_start`` only samples t ≥ t_start count, and the answer is measured from t_start."""
    t = np.asarray(t, float)
    a = np.asarray(angle, float)
    t0 = t[0] if t_start is None else t_start
    m = t >= t0
    t, a = t[m], a[m]
    if len(t) == 0 or a[-1] > threshold:
        return float("nan")
    above = np.nonzero(a > threshold)[0]
    return float(t[above[-1] + 1] - t0) if len(above) else 0.0


def peak_after(t, angle, onset, t_end=None) -> float:
    """Largest angle at or after a disturbance onset."""
    return max_abs(t, angle, (onset, t_end))


def recovery_time(t, angle, onset, threshold) -> float:
    """Time after the onset until the angle stays ≤ threshold (0 if it never leaves it)."""
    return settling_time(t, angle, threshold, t_start=onset)


def control_effort(t, tau, window=None) -> float:
    """∫ ‖tau‖² dt [N²·m²·s] by the trapezoid rule."""
    t = np.asarray(t, float)
    m = _window(t, window)
    if m.sum() < 2:
        return float("nan")
    return float(np.trapezoid(np.sum(np.asarray(tau, float)[m] ** 2, axis=1), t[m]))


def chattering_index(t, tau, window=None) -> float:
    """Total variation of tau per second [N·m/s]: Σ ‖tau_{k+1} − tau_k‖ / (t_end − t_start).

    On a decimated log this is a lower bound of the true total variation; the simulator also
    accumulates it at every step (``tau_total_variation``)."""
    t = np.asarray(t, float)
    m = _window(t, window)
    if m.sum() < 2:
        return float("nan")
    x = np.asarray(tau, float)[m]
    span = t[m][-1] - t[m][0]
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) / span)


def estimation_error_rms(t, d, dhat, window=None) -> float:
    """RMS of ‖dhat − d‖ [N·m] over the window (NaN where the controller has no estimate)."""
    dhat = np.asarray(dhat, float)
    if np.all(np.isnan(dhat)):
        return float("nan")
    return rms(t, dhat - np.asarray(d, float), window)


def exponential_rate(t, x, window=None, floor=1e-9) -> float:
    """Decay rate λ [1/s] of the least-squares fit log ‖x‖ ≈ c − λ t over the window, using only
    samples with ‖x‖ > floor (round-off level); NaN with fewer than 3 such samples."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    v = np.abs(x) if x.ndim == 1 else np.linalg.norm(x, axis=1)
    m = _window(t, window) & (v > floor)
    if m.sum() < 3:
        return float("nan")
    slope = np.polyfit(t[m], np.log(v[m]), 1)[0]
    return float(-slope)


def summarize(result, disturbance_onset=None, settle_fraction=0.02) -> dict:
    """The standard metrics of a ``SimulationResult``, from its log.

    threshold: ``settle_fraction`` of the initial error angle (0.1° if the run starts within
    0.1°/settle_fraction of the reference). settling_time: over the samples before the disturbance
    onset (the whole run without a disturbance, with one from t = 0, or when the run ends before
    the onset), the time from which θ stays ≤ the threshold; NaN if θ is above it at the last of
    those samples. With a disturbance onset: the peak θ, RMS θ and estimation error from the onset
    on, and the recovery time to the same threshold; each NaN when no sample is at or after the
    onset.
    """
    t = result.t
    ang = error_angle_deg(result.psi)
    if len(t) == 0:
        return {}
    thr = settle_fraction * ang[0] if ang[0] > 0.1 / settle_fraction else 0.1
    onset = None if disturbance_onset is None else float(disturbance_onset)
    before = np.ones(len(t), dtype=bool) if onset is None or onset <= t[0] else t < onset
    out = {
        "initial_error_deg": float(ang[0]),
        "final_error_deg": float(ang[-1]),
        "settling_threshold_deg": float(thr),
        "settling_time": settling_time(t[before], ang[before], thr),
        "rms_error_deg": rms(t, ang),
        "max_error_deg": max_abs(t, ang),
        "effort": control_effort(t, result.tau),
        "chattering_index_log": chattering_index(t, result.tau),
        "max_abs_dtau": max_abs(t, result.dtau) if not np.all(np.isnan(result.dtau)) else float("nan"),
    }
    if onset is not None:
        after = (onset, None)
        out.update({
            "disturbance_onset": onset,
            "max_error_before_onset_deg": max_abs(t, ang, (None, onset)),
            "peak_error_after_onset_deg": peak_after(t, ang, onset),
            "rms_error_after_onset_deg": rms(t, ang, after),
            "recovery_time": recovery_time(t, ang, onset, thr),
            "dhat_error_rms": estimation_error_rms(t, result.d, result.dhat, after),
        })
    return out


def log_metrics(result, actuator=None) -> dict:
    """The ``LOG`` metrics of a run (the loop's own, every step, are in ``result.loop_metrics``): the
    initial error, the chattering index and largest ‖dτ/dt‖ of the logged samples; around the
    disturbance onset the largest error before it, the RMS error after it and the disturbance
    estimate's error after it (and, settled, from ``ESTIMATE_DELAY`` after it); with ``actuator``,
    the rotor saturation fraction."""
    t = result.t
    if len(t) == 0:
        return {}
    ang = result.error_angle_deg if hasattr(result, "error_angle_deg") else error_angle_deg(result.psi)
    out = {
        "initial_error_deg": float(ang[0]),
        "chattering_index_log": chattering_index(t, result.tau),
        "max_abs_dtau": max_abs(t, result.dtau) if not np.all(np.isnan(result.dtau)) else float("nan"),
    }
    onset = result.disturbance_onset
    if onset is not None:
        after = (onset, None)  # every function here is NaN on an empty window
        settled = (onset + ESTIMATE_DELAY, None)
        err = estimation_error_rms(t, result.d, result.dhat, settled) if result.success else math.nan
        d_rms = rms(t, result.d, settled)
        out.update({
            "max_error_before_onset_deg": max_abs(t, ang, (None, onset)),
            "rms_error_after_onset_deg": rms(t, ang, after),
            "dhat_error_rms": estimation_error_rms(t, result.d, result.dhat, after),
            "dhat_error_rms_settled": err,
            "dhat_error_ratio": float(err / d_rms) if d_rms > 0 else math.nan,
        })
    if actuator is not None:
        out["rotor_saturation_fraction"] = rotor_saturation_fraction(result.tau, actuator)
    return out


def rotor_saturation_fraction(tau, actuator) -> float:
    """Share of the finite torques ``tau`` (n, 3) that ``actuator`` cannot give without clipping a
    rotor (``Actuator.rotors_clipped``: 0 for an actuator without rotors); NaN for none."""
    tau = np.asarray(tau, float)
    ok = np.all(np.isfinite(tau), axis=1)
    if not ok.any():
        return math.nan
    return float(np.mean(actuator.rotors_clipped(tau[ok])))
