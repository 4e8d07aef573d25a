"""Plotly figures of the results: a run's time series on linked axes with Theorem 1's steps marked,
the body frame against the desired frame in 3-D (animated), overlays of several runs, a flight's
path. Each function takes the data and returns a ``plotly.graph_objects.Figure``; nothing here
reads or writes files. Time in seconds, angles in degrees. Titles and labels are the caller's
plain strings: each is escaped here (``escape.plotly_text``), so Plotly shows it as written.

A page keeps at most ``MAX_POINTS`` samples of a curve (every k-th row of the log, the last one
kept), so a long run's page stays small; the files beside it hold every row."""

from __future__ import annotations

import math

import numpy as np

from so3control.apps.html.escape import plotly_text

MAX_POINTS = 2500
AXES = ("x", "y", "z")
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c")
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")
FRAMES = 120  # frames of the 3-D animation
MARK_ROW = 14  # [px] height of a row of the marks' labels (onset, t₁, t₂, t₃) above the first panel
MARK_CHAR = 7.0  # [px] the width of a character of those labels (11 px font), at most
MARK_MIN_WIDTH = 450.0  # [px] the narrowest plot area the labels are kept apart in (a narrow window, a notebook)
LOG_FLOOR = 1e-12  # a log axis cannot show 0: values at or below this are left out (said on the figure)


def thin(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spaced rows of ``n``, the first and last included."""
    if n <= max_points:
        return np.arange(n)
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
    return idx


def _floored(y):
    y = np.asarray(y, float)
    return np.where(np.isfinite(y) & (y > LOG_FLOOR), y, np.nan)


def _finite_any(x) -> bool:
    return bool(np.isfinite(np.asarray(x, float)).any())


def run_timeseries(res, title: str = ""):
    """The error angle, τ, dτ/dt, d̄ against d, and Theorem 1's quantities (‖d̄ − d‖, ‖s‖, ‖x1‖, Ψ)
    of a ``SimulationResult`` on one shared time axis (zoom one, all follow), the disturbance onset
    and the monitor's t₁, t₂, t₃ marked as vertical lines on every panel."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    i = thin(len(res.t))
    t = res.t[i]
    panels = [("attitude error angle [deg] (log)", True)]
    panels.append(("torque τ [N·m]", False))
    has_dtau, has_dhat = _finite_any(res.dtau), _finite_any(res.dhat)
    has_proof = _finite_any(res.s)
    if has_dtau:
        panels.append(("dτ/dt [N·m/s]", False))
    if has_dhat:
        same = np.allclose(res.d, res.d[:, :1], rtol=0, atol=1e-12 * max(1.0, float(np.nanmax(np.abs(res.d)))))
        panels.append(("estimate d̄ (solid) and d (dotted) [N·m]"
                       + ("; d is the same on x, y, z: its three curves are drawn on top of each other" if same
                          else ""), False))
    if has_proof:
        panels.append(("Theorem 1: |d̄ − d|, |s|, |x1|, Ψ (log)", True))
    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.045,
                        subplot_titles=[p[0] for p in panels])
    row = 1
    fig.add_trace(go.Scatter(x=t, y=_floored(res.error_angle_deg[i]), name="error angle", line=dict(width=1.4),
                             legendgroup="angle"), row=row, col=1)
    fig.update_yaxes(type="log", row=row, col=1, exponentformat="power")
    for name, y, dash in (("τ", res.tau, None), ("dτ/dt", res.dtau if has_dtau else None, None)):
        if y is None:
            continue
        row += 1
        for k in range(3):
            fig.add_trace(go.Scatter(x=t, y=y[i, k], name=f"{name}_{AXES[k]}", line=dict(color=COLORS[k], width=1,
                                                                                         dash=dash),
                                     legendgroup=name), row=row, col=1)
    if has_dhat:
        row += 1
        for k in range(3):
            fig.add_trace(go.Scatter(x=t, y=res.dhat[i, k], name=f"d̄_{AXES[k]}",
                                     line=dict(color=COLORS[k], width=1.2), legendgroup="dhat"), row=row, col=1)
            fig.add_trace(go.Scatter(x=t, y=res.d[i, k], name=f"d_{AXES[k]}",
                                     line=dict(color=COLORS[k], width=1.6, dash="dot"), legendgroup="d"),
                          row=row, col=1)
    if has_proof:
        row += 1
        curves = (("|d̄ − d| [N·m]", np.linalg.norm(res.dhat - res.d, axis=1), COLORS[0]),
                  ("|s|", np.linalg.norm(res.s, axis=1), COLORS[1]),
                  ("|x1| [N·m·s]", np.linalg.norm(res.x1, axis=1), COLORS[2]),
                  ("Ψ", res.psi, "#9467bd"))
        for name, y, color in curves:
            fig.add_trace(go.Scatter(x=t, y=_floored(y[i]), name=name, line=dict(color=color, width=1),
                                     legendgroup="proof"), row=row, col=1)
        fig.update_yaxes(type="log", row=row, col=1, exponentformat="power")
    # the marks' labels in a strip above the first panel, staggered where marks are close (t₁, t₂, t₃
    # a few ms apart), and the first panel's title lifted above the strip, so no label covers it
    marks = sorted(theorem_marks(res), key=lambda m: m[1])
    span = float(t[-1] - t[0]) or 1.0
    levels, ends = [], {}  # row → where its last label ends [s]
    for name, x, color, dash in marks:
        level = next(k for k in range(len(marks) + 1) if x > ends.get(k, -math.inf))
        # a label covers [x, x + its width]: MARK_CHAR px a character of a plot MARK_MIN_WIDTH px wide
        ends[level] = x + (MARK_CHAR * len(name) + 4) / MARK_MIN_WIDTH * span
        levels.append(level)
        fig.add_vline(x=x, line=dict(color=color, width=1, dash=dash), row="all", col=1)
        fig.add_annotation(x=x, y=1.0, yref="paper", text=name, showarrow=False, font=dict(color=color, size=11),
                           xanchor="left", yanchor="bottom", yshift=MARK_ROW * level)
    strip = MARK_ROW * (max(levels) + 1) if levels else 0
    fig.layout.annotations[0].update(yshift=strip)  # the first panel's title (make_subplots' first annotation)
    fig.update_xaxes(title_text="t [s]", row=len(panels), col=1)
    buttons = _zoom_buttons(fig, t, res)
    if buttons:  # in the top margin, beside the title, above the marks' strip
        plot_h = 230 * len(panels) - 50  # the panels' height: the figure's less its top and bottom margins
        fig.update_layout(updatemenus=[dict(type="buttons", direction="left", x=0.3, xanchor="left",
                                            y=1.0 + (strip + 34) / plot_h, yanchor="bottom", showactive=True,
                                            pad=dict(t=0, b=0), font=dict(size=11), buttons=buttons)])
    fig.update_layout(title=dict(text=plotly_text(title), x=0.01, y=1.0, yref="container", yanchor="top",
                                 pad=dict(t=12)),
                      height=230 * len(panels) + 80 + strip, hovermode="x unified",
                      margin=dict(l=70, r=20, t=80 + strip, b=50), legend=dict(groupclick="toggleitem"),
                      template="plotly_white")
    fig.add_annotation(text=f"log panels: values ≤ {LOG_FLOOR:g} (exact zeros) left out", x=1, y=0,
                       xref="paper", yref="paper", xanchor="right", yanchor="top", yshift=-28, showarrow=False,
                       font=dict(size=10, color="#666"))
    return fig


def _zoom_buttons(fig, t, res) -> list[dict]:
    """Buttons that show the whole run, its start, or the transient after the disturbance onset: the
    time axis set to the window and every panel's value axis to its curves within it (a button sets
    both, since Plotly's autorange would keep the whole run's values)."""
    onset, t0, t1 = res.disturbance_onset, float(t[0]), float(t[-1])
    settle = res.loop_metrics.get("settling_time")
    start_end = min(t1, t0 + max(2.0, 3.0 * settle if settle and math.isfinite(settle) else 2.0))
    if onset is not None and t0 < onset < t1:
        start_end = min(start_end, onset)
    windows = [("the start", t0, start_end)]
    if onset is not None and t0 < onset < t1:
        windows.append(("after the onset", max(t0, onset - 0.3), min(t1, onset + 3.0)))
    if all(b - a > 0.6 * (t1 - t0) for _, a, b in windows):
        return []  # a short run: the whole of it is already the transient
    whole = {"xaxis.autorange": True}
    axes = {}  # the layout name of each panel's value axis → [curves, log?]
    for tr in fig.data:
        name = "yaxis" + (tr.yaxis[1:] if tr.yaxis and tr.yaxis != "y" else "")
        axes.setdefault(name, [[], fig.layout[name].type == "log"])[0].append(np.asarray(tr.y, float))
    for name in axes:
        whole[f"{name}.autorange"] = True
    out = [dict(label="whole run", method="relayout", args=[whole])]
    for label, a, b in windows:
        m = (t >= a) & (t <= b)
        args = {"xaxis.range": [a, b]}
        for name, (curves, log) in axes.items():
            v = np.concatenate([c[m] for c in curves])
            v = v[np.isfinite(v) & (v > 0)] if log else v[np.isfinite(v)]
            if not len(v):
                continue
            lo, hi = (np.log10(v.min()), np.log10(v.max())) if log else (v.min(), v.max())
            pad = 0.06 * (hi - lo) if hi > lo else (0.3 if log else max(abs(hi), 1e-12) * 0.1)
            args[f"{name}.range"] = [float(lo - pad), float(hi + pad)]
        out.append(dict(label=f"{label} ({a:.3g}–{b:.3g} s)", method="relayout", args=[args]))
    return out


def theorem_marks(res) -> list[tuple[str, float, str, str]]:
    """(label, t [s], colour, dash) of the onset and of the monitor's t₁, t₂, t₃, before the onset
    and after it (the re-convergence), where finite."""
    lm, onset = res.loop_metrics, res.disturbance_onset
    marks = []
    if onset is not None:
        marks.append(("onset", onset, "#444", "solid"))
    for suffix, t0, dash in (("", 0.0, "dash"), ("_after_onset", onset, "dashdot")):
        if t0 is None:
            continue
        for k, sub in ((1, "₁"), (2, "₂"), (3, "₃")):
            v = lm.get(f"proof_t{k}{suffix}")
            if v is not None and math.isfinite(v):
                marks.append((f"t{sub}" + ("'" if suffix else ""), t0 + v, COLORS[k - 1], dash))
    return marks


def attitude_animation(res, frames: int = FRAMES, title: str = ""):
    """The body frame (solid: R e_x, R e_y, R e_z) against the desired frame (dashed: R_d e_i) in
    the inertial frame, with the trail of the body x axis' tip; play, pause and a time slider.
    Frames are evenly spaced in time."""
    import plotly.graph_objects as go

    title = plotly_text(title)
    idx, ticks = frame_times(res.t, frames)
    R, R_d = res.R[idx], res.R_d[idx]
    t, angle = res.t[idx], res.error_angle_deg[idx]

    def traces(j):
        out = []
        for k in range(3):
            b, d = R[j][:, k], R_d[j][:, k]
            out.append(go.Scatter3d(x=[0, b[0]], y=[0, b[1]], z=[0, b[2]], mode="lines+markers",
                                    marker=dict(size=[0, 5], color=COLORS[k]), line=dict(color=COLORS[k], width=8),
                                    name=f"body {AXES[k]}"))
            out.append(go.Scatter3d(x=[0, d[0]], y=[0, d[1]], z=[0, d[2]], mode="lines",
                                    line=dict(color=COLORS[k], width=4, dash="dash"), name=f"desired {AXES[k]}"))
        tip = R[: j + 1, :, 0]
        out.append(go.Scatter3d(x=tip[:, 0], y=tip[:, 1], z=tip[:, 2], mode="lines",
                                line=dict(color="#888", width=2), name="trail of body x"))
        return out

    def label(j):
        return f"t = {t[j]:.3g} s, error {angle[j]:.3g}°"

    fig = go.Figure(data=traces(0),
                    frames=[go.Frame(data=traces(j), name=str(j), layout=dict(title_text=f"{title} {label(j)}"))
                            for j in range(len(idx))])
    steps = [dict(method="animate", label=f"{ticks[j]:g}",
                  args=[[str(j)], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                       transition=dict(duration=0))]) for j in range(len(idx))]
    rng = [-1.1, 1.1]
    fig.update_layout(
        title=dict(text=f"{title} {label(0)}", x=0.01), height=620, template="plotly_white",
        scene=dict(xaxis=dict(range=rng, title="x"), yaxis=dict(range=rng, title="y"),
                   zaxis=dict(range=rng, title="z"), aspectmode="cube"),
        margin=dict(l=10, r=10, t=60, b=10),
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=0.0, xanchor="left", yanchor="top",
                          pad=dict(t=40, r=10), showactive=False,
                          buttons=[dict(label="▶ play", method="animate",
                                        args=[None, dict(frame=dict(duration=60, redraw=True), fromcurrent=True,
                                                         transition=dict(duration=0))]),
                                   dict(label="❚❚ pause", method="animate",
                                        args=[[None], dict(frame=dict(duration=0, redraw=False), mode="immediate",
                                                           transition=dict(duration=0))])])],
        sliders=[dict(active=0, steps=steps, x=0.2, len=0.8, y=0.0, yanchor="top", pad=dict(t=30),  # clear of ▶ ❚❚
                      currentvalue=dict(prefix="t = ", suffix=" s"))])
    return fig


def frame_times(t, frames: int = FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """The rows of the log an animation shows and the time [s] its slider names each by: times on
    a round step (1, 2 or 5 × 10^k s, the smallest that needs at most ``frames`` frames), each shown
    by the row nearest it, so the slider reads 0, 0.2, 0.4, ... seconds (not 1.01, 2.02, ...)."""
    t = np.asarray(t, float)
    t0, t1 = float(t[0]), float(t[-1])
    if len(t) < 2 or t1 <= t0:
        return np.arange(len(t)), t.copy()
    raw = (t1 - t0) / max(frames - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw * (1 - 1e-9))
    ticks = np.round(np.arange(math.ceil(t0 / step - 1e-9), math.floor(t1 / step + 1e-9) + 1) * step, 12)
    idx = np.clip(np.searchsorted(t, ticks), 0, len(t) - 1)
    earlier = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[earlier] - ticks) <= np.abs(t[idx] - ticks), earlier, idx)
    idx = np.unique(idx)  # a log sparser than the step: one frame a row, named by its time on the step
    return idx, np.round(np.round(t[idx] / step) * step, 12)


def overlay(curves: dict, title: str = ""):
    """``curves``: label → (t, error angle [deg], ‖τ‖ [N·m]); error angle (log) and ‖τ‖ on a shared
    time axis, one colour and one legend entry per label (a click on it hides both panels' curves)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("attitude error angle [deg] (log)", "|τ| commanded [N·m]"))
    for j, (label, (t, ang, tau)) in enumerate(curves.items()):
        label = plotly_text(label)
        color = PALETTE[j % len(PALETTE)]
        dash = ("solid", "dash", "dot")[(j // len(PALETTE)) % 3]  # the colours repeat from the 11th curve on
        i = thin(len(t))
        fig.add_trace(go.Scatter(x=t[i], y=_floored(ang[i]), name=label, legendgroup=label,
                                 line=dict(color=color, width=1.3, dash=dash)), row=1, col=1)
        fig.add_trace(go.Scatter(x=t[i], y=tau[i], name=label, legendgroup=label, showlegend=False,
                                 line=dict(color=color, width=1.1, dash=dash)), row=2, col=1)
    fig.update_yaxes(type="log", exponentformat="power", row=1, col=1)
    fig.update_xaxes(title_text="t [s]", row=2, col=1)
    fig.update_layout(title=dict(text=plotly_text(title), x=0.01), height=640, template="plotly_white",
                      hovermode="x unified",
                      margin=dict(l=70, r=20, t=70, b=50))
    return fig


def flight_path(paths: dict, reference: np.ndarray, title: str = ""):
    """The 3-D path of each flight (label → (n, 3) positions [m]) against the reference (dashed), on
    equal axes: a millimetre off the path looks like a millimetre."""
    import plotly.graph_objects as go

    fig = go.Figure()
    i = thin(len(reference))
    fig.add_trace(go.Scatter3d(x=reference[i, 0], y=reference[i, 1], z=reference[i, 2], mode="lines",
                               name="reference", line=dict(color="black", width=5, dash="dash")))
    for j, (label, x) in enumerate(paths.items()):
        i = thin(len(x))
        fig.add_trace(go.Scatter3d(x=x[i, 0], y=x[i, 1], z=x[i, 2], mode="lines", name=plotly_text(label),
                                   line=dict(color=PALETTE[j % len(PALETTE)], width=3)))
    allp = np.vstack([reference] + list(paths.values()))
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    center, half = 0.5 * (lo + hi), max(0.5 * float((hi - lo).max()), 0.05)
    scene = {f"{a}axis": dict(range=[center[k] - 1.05 * half, center[k] + 1.05 * half], title=f"{a} [m]")
             for k, a in enumerate(AXES)}
    fig.update_layout(title=dict(text=plotly_text(title), x=0.01), height=600, template="plotly_white",
                      scene=dict(**scene, aspectmode="cube"), margin=dict(l=10, r=10, t=60, b=10))
    return fig


def flight_errors(flights: dict, title: str = ""):
    """Position error [mm] and attitude error [deg] (log) of each flight (label → FlightResult)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("|x − x_ref| [mm] (log)", "attitude error [deg] (log)"))
    for j, (label, r) in enumerate(flights.items()):
        label = plotly_text(label)
        color = PALETTE[j % len(PALETTE)]
        i = thin(len(r.t))
        fig.add_trace(go.Scatter(x=r.t[i], y=_floored(1e3 * r.column("position_error_m")[i]), name=label,
                                 legendgroup=label, line=dict(color=color, width=1.2)), row=1, col=1)
        fig.add_trace(go.Scatter(x=r.t[i], y=_floored(r.column("attitude_error_deg")[i]), name=label,
                                 legendgroup=label, showlegend=False, line=dict(color=color, width=1.2)),
                      row=2, col=1)
    fig.update_yaxes(type="log", exponentformat="power")
    fig.update_xaxes(title_text="t [s]", row=2, col=1)
    fig.update_layout(title=dict(text=plotly_text(title), x=0.01), height=620, template="plotly_white",
                      hovermode="x unified",
                      margin=dict(l=70, r=20, t=70, b=50))
    return fig


def rotor_speeds(flights: dict, title: str = ""):
    """Every rotor's speed [rad/s] of each flight; one legend entry per flight hides its rotors."""
    import plotly.graph_objects as go

    fig = go.Figure()
    for j, (label, r) in enumerate(flights.items()):
        # the hover shows the trace's name (%{fullData.name}), not the label pasted into the template,
        # where a "%{...}" in it would be read as a field
        label = plotly_text(label)
        color = PALETTE[j % len(PALETTE)]
        cols = [c for c in r.columns if c.startswith("rotor_speed_") and "cmd" not in c]
        i = thin(len(r.t))
        for k, c in enumerate(cols):
            fig.add_trace(go.Scatter(x=r.t[i], y=r.column(c)[i], name=label, legendgroup=label,
                                     showlegend=k == 0, line=dict(color=color, width=0.9),
                                     hovertemplate=f"%{{fullData.name}}, rotor {plotly_text(c.rsplit('_', 1)[1])}: "
                                                   "%{y:.4g} rad/s<extra></extra>"))
    fig.update_layout(title=dict(text=plotly_text(title), x=0.01), height=420, template="plotly_white",
                      xaxis_title="t [s]", yaxis_title="rotor speed [rad/s]", margin=dict(l=70, r=20, t=60, b=50))
    return fig
