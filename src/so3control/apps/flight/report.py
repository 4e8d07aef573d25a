"""What a flight leaves: its log, metrics and figures (``write``), and a comparison of the listed
controllers against RotorPy's SE3Control (``compare``: ``results.csv``, ``report.md``, figures).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from so3control import _files
from so3control._text import fmt as _fmt
from so3control._text import md_cell
from so3control.apps.flight.run import METRICS, FlightResult, fly
from so3control.apps.flight.spec import SE3_LABEL, Flight

# -- output --------------------------------------------------------------------------------------


def _figure(w=7.0, h=3.6):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h))


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    _files.save_figure(fig, path)
    return path


def figures(results: dict, out, title: str = "") -> list[Path]:
    """Figures of one or more flights (label → FlightResult), overlaid: the 3-D path against the
    reference, position and attitude error, rotor speeds and d̄ against d (for one flight)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    first = next(iter(results.values()))
    fig = _figure(6, 5)
    ax = fig.add_subplot(projection="3d")
    ref = first.vec("x_ref")
    for label, r in results.items():
        ax.plot(*r.vec("x").T, lw=1.0, label=label)
    ax.plot(*ref.T, "k--", lw=1.4, label="reference", zorder=10)  # drawn last: on top of the paths
    # equal ranges on the three axes (at least 10 cm): a sub-millimetre wiggle stays sub-millimetre
    pts = np.vstack([ref] + [r.vec("x") for r in results.values()])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    center, half = 0.5 * (pts.min(axis=0) + pts.max(axis=0)), max(0.5 * float(np.ptp(pts, axis=0).max()), 0.05)
    for k, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(center[k] - 1.05 * half, center[k] + 1.05 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"path {title}", fontsize=10)
    paths.append(_save(fig, out / "path3d.png"))
    fig = _figure(7, 5.4)
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for label, r in results.items():
        ax1.semilogy(r.t, np.maximum(1e3 * r.column("position_error_m"), 1e-6), lw=1.0, label=label)
        ax2.semilogy(r.t, np.maximum(r.column("attitude_error_deg"), 1e-8), lw=1.0, label=label)
    ax1.set_ylabel("|x − x_ref| [mm]")
    ax2.set_ylabel("attitude error [deg]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax1.set_title(f"position and attitude error {title}", fontsize=10)
    paths.append(_save(fig, out / "errors.png"))
    fig = _figure()
    ax = fig.add_subplot()
    for j, (label, r) in enumerate(results.items()):
        speeds = r.data[:, [i for i, c in enumerate(r.columns) if c.startswith("rotor_speed_") and "cmd" not in c]]
        for k in range(speeds.shape[1]):
            ax.plot(r.t, speeds[:, k], lw=0.8, color=f"C{j}", label=label if k == 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"rotor speeds {title}", fontsize=10)
    paths.append(_save(fig, out / "rotor_speeds.png"))
    with_dhat = {k: r for k, r in results.items() if r.has_dhat}
    if with_dhat:
        fig = _figure(7, 5.4)
        axes = [fig.add_subplot(3, 1, i + 1) for i in range(3)]
        for i, ax in enumerate(axes):
            ax.plot(first.t, first.vec("d")[:, i], "k:", lw=1.2, label="d (model)")
            for label, r in with_dhat.items():
                ax.plot(r.t, r.vec("dhat")[:, i], lw=0.9, label=f"d̄ {label}")
            ax.set_ylabel(f"{'xyz'[i]} [N·m]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title(f"disturbance estimate d̄ and d {title}", fontsize=10)
        paths.append(_save(fig, out / "dhat.png"))
    return paths


def write(res: FlightResult, out, plots: bool = True) -> list[str]:
    """``timeseries.parquet``, ``metrics.json`` and (``plots``) the figures of one flight into ``out``."""
    output = out if isinstance(out, _files.Output) else _files.Output(out, "fly")
    res.to_parquet(output.path("timeseries.parquet"))
    info = {"flight": res.flight, "vehicle": res.vehicle, "controller": res.controller, **res.metrics}
    output.write_text("metrics.json", json.dumps(info, indent=2, allow_nan=True) + "\n")
    written = ["timeseries.parquet", "metrics.json"]
    if plots:
        title = f"({res.flight}, {res.vehicle}, {res.controller})"
        paths = figures({res.controller: res}, output.out, title)
        output.add(paths)
        written += [p.name for p in paths]
        from so3control.apps import html

        output.add([html.build(output.out)])
        written.append("report.html")
    output.done()
    return written


def compare(flight: Flight, out, plots: bool = True, progress=None):
    """Fly SE3 and every listed controller; write ``results.csv``, ``report.md`` and figures. Returns
    the rows as ``compare.Comparison`` (a list of dicts with ``out``; in a notebook, the report's
    figures), as ``compare.run_suite`` does."""
    output = _files.Output(out, "fly --compare")
    out = output.out
    labels = [SE3_LABEL] + [c.label for c in flight.controllers]
    results, rows = {}, []
    names = _files.distinct_names(labels, "controller")
    for label in labels:
        res = fly(flight, label)
        results[label] = res
        res.to_parquet(output.path(f"logs/{names[label]}.parquet"))
        rows.append({"flight": flight.name, "vehicle": flight.vehicle, "controller": label, **res.metrics,
                     "error_components_mm": error_components(res, flight.startup)})
        if progress:
            progress(label, res)
    cols = ["flight", "vehicle", "controller", "status"] + [m[0] for m in METRICS] + ["disturbance_rms"]
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(cols)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols])
    output.write_text("results.csv", text.getvalue())
    if plots:
        output.add(figures(results, out, f"({flight.name}, {flight.vehicle})"))
    output.write_text("report.md", report(flight, rows))
    if plots:
        from so3control.apps import html

        output.add([html.build(output.out)])
    output.done()
    from so3control.apps.compare import Comparison

    return Comparison(rows, output.out)


def error_components(res: FlightResult, startup: float):
    """Mean position error [mm] (3,) after the start-up along the velocity (+: ahead), across it
    (horizontal, +: left of travel) and vertically (+: above); None when the vehicle hardly moves."""
    m = res.t >= startup
    v = res.vec("v")[m]
    speed = np.linalg.norm(v, axis=1)
    if not m.any() or float(np.median(speed)) < 0.1:
        return None
    e = res.vec("e_x")[m]
    along = v / speed[:, None]
    left = np.cross([0.0, 0.0, 1.0], along)
    left /= np.maximum(np.linalg.norm(left, axis=1), 1e-12)[:, None]
    return [float(1e3 * np.mean(np.sum(e * along, axis=1))), float(1e3 * np.mean(np.sum(e * left, axis=1))),
            float(1e3 * np.mean(e[:, 2]))]


def report(flight: Flight, rows: list[dict]) -> str:
    """The comparison table (best value per column in bold) and what it says about SE3."""
    cols = [m[0] for m in METRICS]
    ok = [r for r in rows if r["status"] == "ok"]
    best = {c: min((r[c] for r in ok if math.isfinite(r[c])), default=None) for c in cols}
    lines = [f"# Flight `{flight.name}` on the {flight.vehicle}", "", " ".join(flight.description.split()), "",
             f"{flight.duration:g} s at {flight.control_rate_hz:g} Hz, aerodynamics {'on' if flight.aero else 'off'}, "
             f"wind {flight.wind['type']}, {len(flight.disturbances)} payload torque term(s); metrics after "
             f"t = {flight.startup:g} s. `se3` is RotorPy's SE3Control; every other row keeps its position loop and "
             "thrust and replaces only its moment. All fly RotorPy's `cmd_ctbm`. Smaller is better; best in **bold**.",
             "", "| metric | unit | meaning |", "|---|---|---|"]
    lines += [f"| {m} | {u} | {d} |" for m, u, d in METRICS]
    lines += ["", "| controller | status | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for r in rows:
        cells = [(f"**{_fmt(r[c])}**" if best[c] is not None and r[c] == best[c] else _fmt(r[c])) for c in cols]
        lines.append(f"| {md_cell(r['controller'])} | {md_cell(r['status'])} | " + " | ".join(cells) + " |")
    lines += ["", "![path](path3d.png) ![errors](errors.png)", "![rotor speeds](rotor_speeds.png)"]
    if any(math.isfinite(r["dhat_error_rms"]) for r in rows):
        lines.append("![d̄](dhat.png)")
    se3 = next(r for r in rows if r["controller"] == SE3_LABEL)
    wins = [(c, [r["controller"] for r in ok if r["controller"] != SE3_LABEL and r[c] > se3[c]])
            for c in ("position_rms_mm", "position_peak_mm", "attitude_rms_deg", "attitude_peak_deg")]
    lines += ["", "## Where SE3 is better, and why", ""]
    said = False
    for c, worse in wins:
        if worse and se3["status"] == "ok":
            said = True
            vals = {r["controller"]: r[c] for r in ok}
            others = ", ".join(f"{w} ({_fmt(vals[w])})" for w in worse)
            lines.append(f"- `{c}`: SE3's {_fmt(se3[c])} beats {others}.")
    if not said:
        lines.append("- Nowhere in position or attitude error on this flight.")
    comps = [(r["controller"], r.get("error_components_mm")) for r in ok]
    if any(c is not None for _, c in comps):
        lines += ["", "Mean position error after the start-up [mm], in the frame of travel:", "",
                  "| controller | along the velocity (+ ahead) | across (+ left) | vertical (+ up) |",
                  "|---|---|---|---|"]
        lines += [f"| {md_cell(k)} | {c[0]:.3g} | {c[1]:.3g} | {c[2]:.3g} |" for k, c in comps if c is not None]
    lines += ["", "Every row flies the same position loop (SE3's PD on position, without integral action); an "
              "attitude law only decides how closely the body follows the R_d that loop asks for, so SE3 can be "
              "better only in position, never by tracking R_d more closely."]
    if flight.aero:
        lines += ["", "With the aerodynamics on, parasitic drag and rotor drag (the H-force, ∝ rotor speed × "
                  "airspeed) are *forces* against the airspeed. No attitude law removes a force, and a PD position "
                  "loop leaves an error proportional to it: the rows that track R_d closely all show about the "
                  "same position error, behind the reference (the table above). SE3's own attitude loop lags R_d "
                  "(its attitude RMS above); on a turning path that lag alone displaces the vehicle (it is all of "
                  "SE3's position error on the drag-free circle), and when the two displacements point in roughly "
                  "opposite directions they partly cancel, so SE3 can end up nearer the path while tracking R_d "
                  "worse. That is two errors cancelling, not drag rejection: the cure is in the position loop "
                  "(an integral term, or the drag model fed forward), which no attitude law replaces. What the "
                  "disturbance-estimating law does reject are the aerodynamic *moments* (d̄ against d above)."]
    return "\n".join(lines) + "\n"

