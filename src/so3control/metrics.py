"""Performance metrics: documented pure functions of logged signals.

Signals are numpy arrays on a common time grid ``t`` [s] (n,), vectors shaped (n, 3). Angles are
the attitude error angle θ [deg] with Ψ = 1 − cos θ (eq. 4). A window ``(t0, t1)`` selects
t0 ≤ t ≤ t1 (None: all). Every function returns NaN when its window is empty.

Metrics that need every integration step (largest step-to-step jump of tau and dtau/dt) are
accumulated inside the compiled loop instead, see ``simulator.LOOP_METRICS``.
"""

from __future__ import annotations

import numpy as np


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
    """max |x| over the window (norm per sample for vectors)."""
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
    """∫ |tau|² dt [N²·m²·s] by the trapezoid rule."""
    t = np.asarray(t, float)
    m = _window(t, window)
    if m.sum() < 2:
        return float("nan")
    return float(np.trapezoid(np.sum(np.asarray(tau, float)[m] ** 2, axis=1), t[m]))


def chattering_index(t, tau, window=None) -> float:
    """Total variation of tau per second [N·m/s]: Σ |tau_{k+1} − tau_k| / (t_end − t_start).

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
    """RMS of |dhat − d| [N·m] over the window (NaN where the controller has no estimate)."""
    dhat = np.asarray(dhat, float)
    if np.all(np.isnan(dhat)):
        return float("nan")
    return rms(t, dhat - np.asarray(d, float), window)


def exponential_rate(t, x, window=None, floor=1e-9) -> float:
    """Decay rate λ [1/s] of the least-squares fit log|x| ≈ c − λ t over the window, using only
    samples with |x| > floor (round-off level); NaN with fewer than 3 such samples."""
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
            "dhat_error_rms_after_onset": estimation_error_rms(t, result.d, result.dhat, after),
        })
    return out


def log_metrics(result, settle_fraction=0.02) -> dict:
    """The metrics that only the log can give (the loop's own, every step, are in
    ``result.loop_metrics``): the initial error, the chattering index and largest |dtau/dt| of the
    logged samples, and around the disturbance onset the largest error before it, the RMS error
    after it and the RMS error of the disturbance estimate after it."""
    t = result.t
    if len(t) == 0:
        return {}
    ang = error_angle_deg(result.psi)
    out = {
        "initial_error_deg": float(ang[0]),
        "chattering_index_log": chattering_index(t, result.tau),
        "max_abs_dtau": max_abs(t, result.dtau) if not np.all(np.isnan(result.dtau)) else float("nan"),
    }
    onset = result.disturbance_onset
    if onset is not None:
        after = (onset, None)  # every function here is NaN on an empty window
        out.update({
            "max_error_before_onset_deg": max_abs(t, ang, (None, onset)),
            "rms_error_after_onset_deg": rms(t, ang, after),
            "dhat_error_rms_after_onset": estimation_error_rms(t, result.d, result.dhat, after),
        })
    return out
