"""Figures of a run: the paper's Figs. 1-4, the attitude-error angle, overlays of several runs.

Each ``plot_*`` function draws into the axes it is given (``ax=None``: a new figure) and returns
them, so a figure of your own (a notebook, a subplot grid) can hold them. ``paper_figures`` and
``overlay`` write PNG files, for the CLI. This module never chooses a matplotlib backend: the CLI
selects Agg in ``cli.main``; elsewhere matplotlib's own choice (or yours) stands.
Time in seconds, angles in degrees on labels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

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

    return plt.subplots(figsize=FIGSIZE)[1]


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
    """The paper's Fig. ``figure`` (1: e_R, 2: tau, 3: dtau/dt, 4: d̄ against d) of a run. Returns the axes."""
    name = list(PAPER_FIGURES)[figure - 1]
    quantity, label, unit, caption = PAPER_FIGURES[name]
    ax = plot_components(result, quantity, ax, label, unit, dotted="d" if quantity == "dhat" else None,
                         dotted_label="$d$")
    ax.set_title(f"{caption}{' - ' + title if title else ''}", fontsize=10)
    return ax


def plot_error_angle(result, ax=None, title: str = "", label: str | None = None):
    """The attitude error angle [deg] on a log scale. Returns the axes."""
    ax = _axes(ax)
    ax.semilogy(result.t, np.maximum(result.error_angle_deg, 1e-12), lw=1.0, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("attitude error angle [deg]")
    ax.set_title(f"Attitude error angle (log scale){' - ' + title if title else ''}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    return ax


def plot_overlay(results: dict, quantity: str = "error_angle_deg", ax=None, ylabel: str = "error [deg]",
                 log: bool = True, title: str = ""):
    """One curve per labelled result of a scalar quantity (an attribute of SimulationResult; the norm
    of a vector one). Returns the axes."""
    ax = _axes(ax)
    for label, r in results.items():
        y = getattr(r, quantity)
        if y.ndim > 1:
            y = np.linalg.norm(y, axis=1)
        (ax.semilogy if log else ax.plot)(r.t, np.maximum(y, 1e-12) if log else y, lw=1.0, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


# -- files, for the CLI ---------------------------------------------------------------------------


def _save(ax, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = ax.figure
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def paper_figures(result, out_dir, title: str = "") -> list[Path]:
    """Write Figs. 1-4 of the paper (e_R; tau; dtau/dt; d̄ solid against d dotted) and
    ``error_angle.png`` into ``out_dir``. Fig. 3 and 4 are drawn only when the controller has
    dtau/dt and d̄."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, (name, (quantity, *_)) in enumerate(PAPER_FIGURES.items(), start=1):
        if np.all(np.isnan(getattr(result, quantity))):
            continue
        paths.append(_save(plot_paper_figure(result, k, title=title), out / name))
    paths.append(_save(plot_error_angle(result, title=title), out / "error_angle.png"))
    return paths


def overlay(results: dict, out_path, quantity: str = "error_angle_deg", ylabel: str = "error [deg]",
            log: bool = True, title: str = "") -> Path:
    """Write ``plot_overlay`` as a PNG file."""
    import matplotlib.pyplot as plt

    ax = plt.subplots(figsize=(7, 3.8))[1]
    return _save(plot_overlay(results, quantity, ax, ylabel, log, title), Path(out_path))
