"""Figures of a run: the paper's Figs. 1-4, the attitude-error angle, Theorem 1 step by step,
overlays of several runs.

Each ``plot_*`` function draws into the axes it is given (``ax=None``: a new figure) and returns
them, so a figure of your own (a notebook, a subplot grid) can hold them. ``paper_figures`` and
``overlay`` write PNG files, for the CLI. This module never chooses a matplotlib backend: the CLI
selects Agg in ``cli.main``; elsewhere matplotlib's own choice (or yours) stands.
Time in seconds, angles in degrees on labels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from so3control._text import suggest
from so3control.exceptions import InputError

AXIS_LABELS = ("x", "y", "z")
COLORS = ("tab:blue", "tab:orange", "tab:green")
FIGSIZE = (7, 3.6)

# quantity: (attribute of SimulationResult, label, unit, caption); the paper's Figs. 1-4
PAPER_FIGURES = {
    "fig1_e_R.png": ("e_R", "$e_R$", "", "Fig. 1: attitude error $e_R$"),
    "fig2_tau.png": ("tau", r"$\tau$", "N·m", r"Fig. 2: torque $\tau$"),
    "fig3_dtau.png": ("dtau", r"$\dot\tau$", "N·m/s", r"Fig. 3: $d\tau/dt$"),
    "fig4_dhat.png": ("dhat", r"$\bar d$", "N·m", r"Fig. 4: estimate $\bar d$ (solid) and applied $d$ (dotted)"),
}


def _axes(ax):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    # constrained layout: the axis labels stay inside the figure when it is saved
    return plt.subplots(figsize=FIGSIZE, layout="constrained")[1]


# what SimulationResult.plot draws: name -> (label, unit, what it is); the names are its attributes
QUANTITIES = {
    "error_angle_deg": ("attitude error angle", "deg", "the angle of R_d^T R, on a log scale"),
    "e_R": ("$e_R$", "", "the attitude error (10)"),
    "e_Omega": (r"$e_\Omega$", "rad/s", "the angular-velocity error (10)"),
    "tau": (r"$\tau$", "N·m", "the commanded torque"),
    "tau_applied": (r"$\tau_{applied}$", "N·m", "the torque the actuator applied"),
    "dtau": (r"$\dot\tau$", "N·m/s", "the torque's derivative"),
    "d": ("$d$", "N·m", "the disturbance applied"),
    "dhat": (r"$\bar d$", "N·m", "the differentiator's estimate of the disturbance"),
    "Omega": (r"$\Omega$", "rad/s", "the body's angular velocity, body frame"),
    "Omega_d": (r"$\Omega_d$", "rad/s", "the desired angular velocity"),
    "s": ("$s$", "", "the sliding variable (16), NaN for laws without it"),
    "x1": ("$x_1$", "N·m·s", "x1 of (9), NaN for laws without it"),
    "psi": (r"$\Psi$", "", "the attitude error function Ψ = tr(I - R_d^T R)/2"),
    "quat_wxyz": ("$q$", "", "the attitude quaternion (w, x, y, z)"),
    "R": ("$R$", "", "the attitude matrix, body to inertial (its nine entries)"),
    "R_d": ("$R_d$", "", "the desired attitude matrix (its nine entries)"),
}


def plot_quantity(result, quantity: str = "error_angle_deg", ax=None):
    """Any quantity of ``QUANTITIES`` against t [s], every curve labelled: a scalar as one curve, a
    vector by its components (x, y, z; w, x, y, z for the quaternion), a matrix by its nine entries
    (colour: the column, line style: the row). Returns the axes."""
    if quantity not in QUANTITIES:
        hint = suggest(quantity, list(QUANTITIES))
        raise InputError(f"cannot plot {quantity!r}" + (hint if "did you mean" in hint else "")
                         + f"; the quantities: {', '.join(QUANTITIES)}")
    if quantity == "error_angle_deg":
        return plot_error_angle(result, ax=ax)
    label, unit, _ = QUANTITIES[quantity]
    x = np.asarray(getattr(result, quantity))
    ax = _axes(ax)
    base = label[:-1] if label.endswith("$") else label
    if x.ndim == 1:
        ax.plot(result.t, x, lw=1.0, label=label)
    elif x.ndim == 2:
        names = "wxyz" if x.shape[1] == 4 else AXIS_LABELS
        for i in range(x.shape[1]):
            ax.plot(result.t, x[:, i], lw=1.0, color=f"C{i}", label=f"{base}_{names[i]}$")
    else:
        for i in range(3):
            for j in range(3):
                ax.plot(result.t, x[:, i, j], lw=1.0, color=COLORS[j], ls=("-", "--", ":")[i],
                        label=f"{base}_{{{i + 1}{j + 1}}}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{label} [{unit}]" if unit else label)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=3 if x.ndim == 3 else 1)
    return ax


def plot_components(result, quantity: str, ax=None, label: str | None = None, unit: str = "",
                    dotted: str | None = None, dotted_label: str | None = None):
    """The x, y, z components of a vector quantity of a ``SimulationResult`` (``"e_R"``, ``"tau"``,
    ``"dtau"``, ``"d"``, ``"dhat"``, ``"e_Omega"``) against t [s]; ``dotted``: a second quantity
    drawn dotted in the same colours. Returns the axes."""
    ax = _axes(ax)
    label = label or quantity
    x = getattr(result, quantity)
    y = getattr(result, dotted) if dotted is not None else None
    for i in range(3):
        ax.plot(result.t, x[:, i], color=COLORS[i], lw=1.0, label=f"{label}$_{AXIS_LABELS[i]}$")
        if y is not None:
            ax.plot(result.t, y[:, i], color=COLORS[i], lw=1.0, ls=":",
                    label=f"{dotted_label or dotted}$_{AXIS_LABELS[i]}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{label} [{unit}]" if unit else label)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2 if y is not None else 1)
    return ax


def plot_paper_figure(result, figure: int, ax=None, title: str = ""):
    """The paper's Fig. ``figure`` (1: e_R, 2: tau, 3: dtau/dt, 4: d̄ against d) of a run. Returns the
    axes. Fig. 4 is drawn one panel per axis (``plot_dhat``): with ``ax=None`` or three axes it
    gets its own three; a single ``ax`` holds all six curves in one panel, where the paper's equal
    d on every axis draws them on top of each other."""
    name = list(PAPER_FIGURES)[figure - 1]
    quantity, label, unit, caption = PAPER_FIGURES[name]
    if quantity == "dhat" and (ax is None or np.ndim(ax) == 1):
        return plot_dhat(result, ax, title=title)
    ax = plot_components(result, quantity, ax, label, unit, dotted="d" if quantity == "dhat" else None,
                         dotted_label="$d$")
    ax.set_title(f"{caption}{' - ' + title if title else ''}", fontsize=10)
    return ax


DHAT_FROM = 12.0  # [s] the RMS of d̄ − d written on Fig. 4 is over t ≥ this (claim 4's window, reproduce)


def plot_dhat(result, axes=None, title: str = ""):
    """Fig. 4 one axis at a time: d̄_i (solid, in the axis' colour) on top of d_i (wide grey, dotted)
    against t [s], x, y, z in three panels sharing t, each with RMS(d̄_i − d_i) over t ≥ 12 s (or the
    last third of a shorter run) written in its corner. The paper's d is the same on every axis, so
    in a single panel the six curves would draw as one. ``axes``: three axes (None: a new figure).
    Returns the three axes."""
    if axes is None:
        import matplotlib.pyplot as plt

        axes = plt.subplots(3, 1, figsize=(7, 6.4), sharex=True)[1]
    t = result.t
    start = DHAT_FROM if t[-1] > DHAT_FROM else t[0] + 2.0 * (t[-1] - t[0]) / 3.0
    late = t >= start
    for i, ax in enumerate(axes):
        d, dhat = result.d[:, i], result.dhat[:, i]
        ax.plot(t, d, color="0.55", lw=2.6, ls=":", label=f"$d_{AXIS_LABELS[i]}$ applied")
        ax.plot(t, dhat, color=COLORS[i], lw=1.0, label=rf"$\bar d_{AXIS_LABELS[i]}$ estimate")
        err = float(np.sqrt(np.mean((dhat[late] - d[late]) ** 2))) if late.any() else float("nan")
        ax.text(0.01, 0.04, rf"RMS($\bar d_{AXIS_LABELS[i]} - d_{AXIS_LABELS[i]}$), t ≥ {start:.3g} s: {err:.2g} N·m",
                transform=ax.transAxes, fontsize=7.5, ha="left", va="bottom",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.8", alpha=0.9))
        ax.set_ylabel(f"{AXIS_LABELS[i]} [N·m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # beside the axes: it covers no curve
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{PAPER_FIGURES['fig4_dhat.png'][3]}, one panel per axis{' - ' + title if title else ''}",
                      fontsize=10)
    return axes


def plot_error_angle(result, ax=None, title: str = "", label: str | None = None):
    """The attitude error angle [deg] on a log scale. Returns the axes."""
    ax = _axes(ax)
    ax.semilogy(result.t, np.maximum(result.error_angle_deg, 1e-12), lw=1.0, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("attitude error angle [deg]\n(values ≤ 1e-12 drawn at 1e-12)", fontsize=8)
    ax.set_title(f"Attitude error angle (log scale){' - ' + title if title else ''}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    return ax


def plot_overlay(results: dict, quantity: str = "error_angle_deg", ax=None, ylabel: str = "error [deg]",
                 log: bool = True, title: str = ""):
    """One curve per labelled result of a scalar quantity (an attribute of SimulationResult; the norm
    of a vector one). The legend stands beside the axes, on the right, where it covers no curve
    (leave room for it in a grid of your own). Returns the axes."""
    ax = _axes(ax)
    for j, (label, r) in enumerate(results.items()):
        y = getattr(r, quantity)
        if y.ndim > 1:
            y = np.linalg.norm(y, axis=1)
        # matplotlib's ten colours repeat from the 11th curve on: dashed, then dotted, tell them apart
        (ax.semilogy if log else ax.plot)(r.t, np.maximum(y, 1e-12) if log else y, lw=1.0, label=label,
                                          ls=("-", "--", ":")[(j // 10) % 3])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{ylabel}\n(values ≤ 1e-12 drawn at 1e-12)" if log else ylabel, fontsize=8 if log else None)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    # beside the axes: inside, a suite's dozen curves leave no corner free ("best" still covers some)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    return ax


def plot_proof(result, ax=None, title: str = ""):
    """Theorem 1 step by step (``monitor``): ‖d̄ − d‖, ‖s‖, ‖x1‖ and Ψ of a logged run of the paper's
    controller on a log scale, the tolerances dotted, t₁, t₂, t₃ marked (before the onset, and the
    re-convergence times after it, from ``loop_metrics``), and beside Ψ the bound of (34) from t₃,
    Ψ(t₃) exp(−∫ k2 dt) with k2 = k1 λmin(J⁻¹)(2 − Ψ). Returns the axes."""
    ax = _axes(ax)
    t = result.t
    lm, tol = result.loop_metrics, result.info.get("monitor", {})
    curves = (("$|\\bar d - d|$ [N·m]", np.linalg.norm(result.dhat - result.d, axis=1), "tol_d", COLORS[0]),
              ("$|s|$", np.linalg.norm(result.s, axis=1), "tol_s", COLORS[1]),
              ("$|x_1|$ [N·m·s]", np.linalg.norm(result.x1, axis=1), "tol_x1", COLORS[2]),
              (r"$\Psi$", result.psi, "psi_floor", "tab:purple"))
    for label, y, key, color in curves:
        ax.semilogy(t, np.maximum(y, 1e-16), lw=1.0, color=color, label=label)
        if key in tol:
            ax.axhline(tol[key], color=color, ls=":", lw=0.8)
    onset = result.disturbance_onset
    marks = []  # (t [s], label, colour): t1, t2, t3 before the onset, t1', t2', t3' after it
    for suffix, t0, ls in (("", 0.0, "--"), ("_after_onset", onset, "-.")):
        if t0 is None:
            continue
        for name, color in (("t1", COLORS[0]), ("t2", COLORS[1]), ("t3", COLORS[2])):
            v = lm.get(f"proof_{name}{suffix}", np.nan)
            if np.isfinite(v):
                ax.axvline(t0 + v, color=color, ls=ls, lw=0.8)
                marks.append((t0 + v, f"$t_{name[1]}$" + ("'" if suffix else ""), color))
    # the labels in a strip above the axes, clear of the curves and the lines, and staggered up where
    # marks are close (t1, t2, t3 a few ms apart), as on report.html: a row is taken when an earlier
    # label in it is within 4 % of the time axis
    span = float(t[-1] - t[0]) or 1.0
    last: dict[int, float] = {}
    rows = 0
    for x, label, color in sorted(marks):
        row = next(r for r in range(len(marks) + 1) if x - last.get(r, -np.inf) > 0.04 * span)
        last[row] = x
        rows = max(rows, row + 1)
        ax.annotate(label, (x, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 2 + 10 * row),
                    textcoords="offset points", color=color, fontsize=8, ha="center", va="bottom",
                    annotation_clip=False)
    t3 = lm.get("proof_t3", np.nan)
    if np.isfinite(t3) and "k2_gain" in tol:
        m = (t >= t3) & (t <= (onset if onset is not None else t[-1]))
        if m.sum() > 1:
            tm, pm = t[m], result.psi[m]
            k2 = tol["k2_gain"] * (2.0 - pm)
            integral = np.concatenate([[0.0], np.cumsum(0.5 * (k2[1:] + k2[:-1]) * np.diff(tm))])
            bound = pm[0] * np.exp(-integral)
            keep = bound > 1e-16
            ax.semilogy(tm[keep], bound[keep], color="k", ls="--", lw=1.0,
                        label=r"bound (34): $\Psi(t_3)\,e^{-\int k_2 dt}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("magnitude (log scale)")
    ax.set_title(f"Theorem 1, step by step{' - ' + title if title else ''}", fontsize=10,
                 pad=6 + 10 * rows)  # above the labels' strip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)  # beside the axes: it covers no curve
    return ax


# -- files, for the CLI ---------------------------------------------------------------------------


def _save(ax, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = (ax if np.ndim(ax) == 0 else np.ravel(ax)[0]).figure
    if fig.get_layout_engine() is None:  # a constrained figure (``_axes``) keeps its own layout
        fig.tight_layout()
    from so3control._files import save_figure

    save_figure(fig, path)  # atomically, and never through a link at ``path``
    plt.close(fig)
    return path


def paper_figures(result, out_dir, title: str = "") -> list[Path]:
    """Write Figs. 1-4 of the paper (e_R; tau; dtau/dt; d̄ solid against d dotted),
    ``error_angle.png`` and, for the paper's controller, ``theorem1.png`` (``plot_proof``) into
    ``out_dir``. Fig. 3 and 4 are drawn only when the controller has dtau/dt and d̄."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, (name, (quantity, *_)) in enumerate(PAPER_FIGURES.items(), start=1):
        if np.all(np.isnan(getattr(result, quantity))):
            continue
        paths.append(_save(plot_paper_figure(result, k, title=title), out / name))
    paths.append(_save(plot_error_angle(result, title=title), out / "error_angle.png"))
    if "monitor" in result.info and not np.all(np.isnan(result.s)):
        import matplotlib.pyplot as plt

        ax = plt.subplots(figsize=(8, 4.4))[1]
        paths.append(_save(plot_proof(result, ax, title=title), out / "theorem1.png"))
    return paths


def overlay(results: dict, out_path, quantity: str = "error_angle_deg", ylabel: str = "error [deg]",
            log: bool = True, title: str = "") -> Path:
    """Write ``plot_overlay`` as a PNG file."""
    import matplotlib.pyplot as plt

    ax = plt.subplots(figsize=(9, 3.8))[1]  # 7 wide for the axes, the rest for the legend beside them
    return _save(plot_overlay(results, quantity, ax, ylabel, log, title), Path(out_path))
