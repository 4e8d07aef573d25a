"""Plotting draws into the caller's axes and leaves matplotlib's backend alone."""

import subprocess
import sys

import numpy as np
import pytest

from so3control.loop.results import SimulationResult
from so3control.loop.simulator import COLUMNS


@pytest.fixture
def result():
    t = np.linspace(0.0, 2.0, 201)
    data = np.zeros((len(t), len(COLUMNS)))
    data[:, 0] = t
    for i, a in enumerate("xyz"):
        data[:, COLUMNS.index(f"eR_{a}")] = 0.3 * np.exp(-(i + 1) * t)
        data[:, COLUMNS.index(f"tau_{a}")] = np.sin(t + i)
        data[:, COLUMNS.index(f"dtau_{a}")] = np.nan  # a controller without dtau/dt
        data[:, COLUMNS.index(f"dhat_{a}")] = np.nan
    data[:, COLUMNS.index("psi")] = 1.0 - np.cos(0.5 * np.exp(-t))
    return SimulationResult(COLUMNS, data)


def test_importing_plotting_keeps_the_users_backend():
    code = ("import matplotlib; matplotlib.use('pdf'); import so3control.apps.plotting, so3control.apps.compare, "
            "so3control.apps.reproduce; print(matplotlib.get_backend())")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "pdf"


def test_plot_functions_draw_into_given_axes_and_return_them(result):
    from matplotlib.figure import Figure

    from so3control.apps import plotting

    fig = Figure()
    axes = fig.subplots(2, 2).ravel()
    assert plotting.plot_paper_figure(result, 1, ax=axes[0]) is axes[0]
    assert plotting.plot_components(result, "tau", ax=axes[1], unit="N·m") is axes[1]
    assert plotting.plot_error_angle(result, ax=axes[2]) is axes[2]
    assert plotting.plot_overlay({"a": result, "b": result}, ax=axes[3], log=False) is axes[3]
    assert len(axes[0].lines) == 3 and len(axes[1].lines) == 3 and len(axes[3].lines) == 2
    np.testing.assert_allclose(axes[0].lines[0].get_ydata(), result.e_R[:, 0])
    assert axes[2].get_yscale() == "log"


def test_paper_figures_skip_what_the_controller_does_not_have(result, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from so3control.apps.plotting import paper_figures

    names = [p.name for p in paper_figures(result, tmp_path)]
    assert names == ["fig1_e_R.png", "fig2_tau.png", "error_angle.png"]
    assert all((tmp_path / n).stat().st_size > 5_000 for n in names)


def test_fig4_draws_each_axis_in_its_own_panel(result, tmp_path):
    """The paper's d is the same on x, y and z, so in one panel d̄ and d of the three axes draw as
    one curve: Fig. 4 gives each axis its panel, d̄_i on top of d_i."""
    import matplotlib

    matplotlib.use("Agg")
    from so3control.apps import plotting

    cols = list(COLUMNS)
    data = result.data.copy()
    for i, a in enumerate("xyz"):
        data[:, cols.index(f"d_{a}")] = 0.1 * np.sin(np.pi * result.t)  # equal on every axis, as the paper's
        data[:, cols.index(f"dhat_{a}")] = 0.1 * np.sin(np.pi * result.t) * (1 - 0.1 * (i + 1))
    res = SimulationResult(COLUMNS, data)
    axes = plotting.plot_paper_figure(res, 4)
    assert len(axes) == 3 and len({id(ax) for ax in axes}) == 3
    for i, ax in enumerate(axes):
        d, dhat = (line.get_ydata() for line in ax.lines[:2])
        np.testing.assert_allclose(d, res.d[:, i])
        np.testing.assert_allclose(dhat, res.dhat[:, i])
        late = res.t >= 2.0 * res.t[-1] / 3.0  # a run shorter than 12 s: its last third
        rms = np.sqrt(np.mean((res.dhat[late, i] - res.d[late, i]) ** 2))
        assert ax.texts[0].get_text().endswith(f": {rms:.2g} N·m") and rms > 0
    assert "fig4_dhat.png" in [p.name for p in plotting.paper_figures(res, tmp_path)]


def test_overlay_legends_stand_beside_the_axes(result):
    from matplotlib.figure import Figure

    from so3control.apps import plotting

    ax = Figure(figsize=(9, 3.8)).subplots()
    plotting.plot_overlay({f"c{k}": result for k in range(12)}, quantity="tau", ax=ax, log=False)
    legend = ax.get_legend()
    x0 = legend.get_bbox_to_anchor().transformed(ax.transAxes.inverted()).x0
    assert x0 > 1.0  # in axes coordinates: beside the axes, on the right
    assert [line.get_linestyle() for line in ax.lines[9:12]] == ["-", "--", "--"]  # colours repeat from the 11th


def _turning(result):
    """``result`` with an attitude turning about z, so R and the quaternion have curves to draw."""
    data = result.data.copy()
    t = data[:, 0]
    for prefix in ("q", "qd"):
        data[:, COLUMNS.index(f"{prefix}_w")] = np.cos(0.3 * t)
        data[:, COLUMNS.index(f"{prefix}_z")] = np.sin(0.3 * t)
    return SimulationResult(COLUMNS, data)


def test_result_plot_labels_every_curve_names_the_quantities_and_keeps_its_labels_when_saved(result, tmp_path):
    """plot("R") drew nine curves under three labels; a wrong name was an AttributeError; a figure
    saved from plot() kept its axis labels only if they happened to fit."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from so3control.apps.plotting import QUANTITIES
    from so3control.exceptions import InputError

    res = _turning(result)
    for name in QUANTITIES:
        ax = res.plot(name, ax=Figure().subplots())
        labels = [line.get_label() for line in ax.lines]
        assert len(set(labels)) == len(labels) and not any(x.startswith("_") for x in labels[1:]), name
    ax = res.plot("R", ax=Figure().subplots())
    assert len(ax.lines) == 9 and ax.lines[5].get_label() == "$R_{23}$"
    np.testing.assert_allclose(ax.lines[1].get_ydata(), -np.sin(0.6 * res.t), atol=1e-12)  # R_12 = -sin(θ)
    assert [x.get_label() for x in res.plot("quat_wxyz", ax=Figure().subplots()).lines] == \
        ["$q_w$", "$q_x$", "$q_y$", "$q_z$"]
    with pytest.raises(InputError, match=r"cannot plot 'torque'; the quantities: error_angle_deg, e_R, .*R_d$"):
        res.plot("torque")
    with pytest.raises(InputError, match=r"did you mean 'tau'"):
        res.plot("taus")
    for name in ("tau", "error_angle_deg", "R"):
        ax = res.plot(name)
        fig = ax.figure
        fig.savefig(tmp_path / f"{name}.png")
        box, renderer = fig.bbox, fig.canvas.get_renderer()
        for text in (ax.xaxis.label, ax.yaxis.label):
            e = text.get_window_extent(renderer)
            assert box.x0 <= e.x0 and e.x1 <= box.x1 and box.y0 <= e.y0 and e.y1 <= box.y1, (name, text.get_text())
        plt.close(fig)
