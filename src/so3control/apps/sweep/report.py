"""The report of a sweep: ``report.md`` and its figures, from the table of trials alone.

Sections: the spec in brief, the success rate (with a 95 % Wilson score interval), success against the
initial error angle, success per grid point, the steps of Theorem 1 that hold against the initial
angle (for the paper's controller, from the monitor's columns ``proof_*``), quantiles of the metrics,
the worst trials with the
command that reruns each, and figures: final error, settling time and success rate against the
initial error angle; histograms of the settling time and of the peak error; the success map over
a 2-D grid. Angles in degrees, times in seconds.
"""

from __future__ import annotations

import math
import shlex
from pathlib import Path

import numpy as np

from so3control._files import real_dir, save_figure
from so3control._text import fmt as _fmt
from so3control._text import md_cell
from so3control.apps.sweep.sampling import grid_point
from so3control.apps.sweep.storage import atomic_write_bytes
from so3control.components.monitor import BOUND_SLACK
from so3control.loop.metrics import select as select_metrics

QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
ONSET_ONLY = {"peak_error_after_onset_deg", "recovery_time"}  # shown only with a disturbance onset
METRICS = tuple((m.name, m.header, m.name in ONSET_ONLY) for m in select_metrics((  # column, label, onset only
    "settling_time", "final_error_deg", "max_error_deg", "peak_error_after_onset_deg", "recovery_time",
    "rms_error_deg", "effort", "max_tau_jump", "max_dtau_jump")))
N_WORST = 10


def _col(table, name):
    if name not in table.column_names:
        return None
    a = table.column(name).to_numpy(zero_copy_only=False)
    return a.astype(float) if a.dtype.kind in "fiu" else a


def _finite(f, x) -> float:
    """f of the finite entries of x (NaN when there are none)."""
    x = x[np.isfinite(x)]
    return float(f(x)) if len(x) else math.nan


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (scipy's ``binomtest``); NaN for n = 0."""
    if n == 0:
        return math.nan, math.nan
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def angle_bins(angle: np.ndarray) -> list[tuple[float, float, np.ndarray]]:
    """(lo, hi, mask) bins of the initial error angle: each distinct value when there are few
    (a grid), else 20° bins over [0, 180]."""
    finite = np.isfinite(angle)
    values = np.unique(np.round(angle[finite], 6))
    if 0 < len(values) <= 12:
        return [(v, v, finite & (np.abs(angle - v) < 1e-6)) for v in values]
    edges = np.arange(0.0, 181.0, 20.0)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = finite & (angle >= lo) & ((angle < hi) if hi < 180 else (angle <= hi))
        if m.any():
            out.append((lo, hi, m))
    return out


def worst_trials(table, n: int = N_WORST) -> np.ndarray:
    """Indices of the worst rows: invalid, diverged, then failed by final error; then, among the
    successes, the slowest to settle (never settled first), then by final error."""
    status = _col(table, "status")
    success = _col(table, "success").astype(bool)
    final = np.nan_to_num(_col(table, "final_error_deg"), nan=np.inf)
    settle = np.nan_to_num(_col(table, "settling_time"), nan=np.inf)
    rank = np.select([status == "invalid", status == "diverged", ~success], [0, 1, 2], 3)
    first = np.where(success, -settle, -final)  # failures by final error, successes by settling time
    second = np.where(success, -final, -settle)
    return np.lexsort((second, first, rank))[:n]


# Theorem 1's steps (``so3control.components.monitor``): a step holds in a trial when its time is finite (the
# quantity ends below its tolerance); the rate holds when Ψ decays at least as fast as the bound k2
STEPS = (("step 1: d̄ → d", "proof_t1"), ("step 2: s → 0", "proof_t2"), ("step 3: x1 → 0", "proof_t3"))


def theorem_counts(table, mask, suffix: str = "") -> dict[str, int] | None:
    """How many trials of ``mask`` have each step of Theorem 1 hold (the monitor's columns; None when
    the sweep's controller has no monitor)."""
    cols = {name: _col(table, f"{col}{suffix}") for name, col in STEPS}
    if any(c is None for c in cols.values()) or not np.isfinite(_col(table, "proof_max_s")).any():
        return None
    out = {name: int(np.isfinite(c[mask]).sum()) for name, c in cols.items()}
    rate = _col(table, f"proof_psi_rate{suffix}")
    excess = _col(table, f"proof_psi_bound_excess{suffix}")
    ok = np.isfinite(rate) & (excess <= BOUND_SLACK)
    out["rate ≥ k2"] = int(ok[mask].sum())
    out["rate measured"] = int(np.isfinite(rate[mask]).sum())
    return out


def _theorem_section(table, bins, has_onset: bool) -> list[str]:
    """'Theorem 1, step by step' against the initial error angle (empty without the monitor)."""
    n = table.num_rows
    if theorem_counts(table, np.ones(n, bool)) is None:
        return []
    L = ["## Theorem 1, step by step", "",
         "In how many trials each step of the proof holds (`so3control.components.monitor`): its time t_i is "
         "finite, i.e.",
         "|d̄ − d|, |s|, |x1| end below their tolerances; \"rate ≥ k2\": after t₃ Ψ decays at least as fast as",
         "the bound of (34) at every step (of the trials where Ψ stays above its floor long enough to measure).", ""]
    windows = [("", "before the disturbance onset" if has_onset else "the whole run")]
    if has_onset:
        windows.append(("_after_onset", "after the onset (re-convergence)"))
    for suffix, label in windows:
        heads = [name for name, _ in STEPS] + ["rate ≥ k2, of measured"]
        L += [f"### {label[0].upper() + label[1:]}", "", "| initial error [deg] | trials | " + " | ".join(heads) + " |",
              "|---|---:|" + "---:|" * len(heads)]
        for b_lo, b_hi, m in bins + [(None, None, np.ones(n, bool))]:
            c = theorem_counts(table, m, suffix)
            k = int(m.sum())
            name = "all" if b_lo is None else (f"{b_lo:g}" if b_lo == b_hi else f"{b_lo:g} – {b_hi:g}")
            cells = [f"{c[h]:,} ({100 * c[h] / k:.1f} %)" if k else "–" for h, _ in STEPS]
            cells.append(f"{c['rate ≥ k2']:,} of {c['rate measured']:,}")
            L.append(f"| {name} | {k:,} | " + " | ".join(cells) + " |")
        L.append("")
    names = [(f"proof_t{i}", f"t{sub} [s]") for i, sub in ((1, "₁"), (2, "₂"), (3, "₃"))]
    names += [(f"{col}_after_onset", label.replace(" [s]", " after the onset [s]")) for col, label in names]
    names += [("proof_psi_rate", "Ψ decay rate after t₃ [1/s]"), ("proof_psi_rate_bound", "its bound k2 [1/s]")]
    for col, label in names:
        x = _col(table, col)
        if x is None or (col.endswith("onset") and not has_onset):
            continue
        xf = x[np.isfinite(x)]
        if len(xf):
            L.append(f"- {label}: median {_fmt(float(np.median(xf)))}, 95 % {_fmt(float(np.quantile(xf, 0.95)))}, "
                     f"max {_fmt(float(xf.max()))} ({len(xf):,} finite)")
    L.append("")
    return L


def rerun_command(spec_arg: str, k: int, out) -> str:
    """The shell command that reruns trial k of a sweep."""
    dest = shlex.quote(str(Path(out) / f"trial-{k}"))
    return f"so3control sweep {shlex.quote(str(spec_arg))} --trial {k} --out {dest}"


def write_report(table, sweep, out, spec_arg: str, plots: bool = True) -> Path:
    """Write ``out/report.md`` (and ``out/figures/*.png`` with ``plots``, and ``report.html`` when ``out`` is the
    sweep's results directory) for a finished sweep."""
    from so3control._version import __version__

    out = Path(out)
    base = sweep.base
    n = table.num_rows
    success = _col(table, "success").astype(bool)
    status = _col(table, "status")
    angle = _col(table, "initial_error_deg")
    has_onset = base.disturbance_onset is not None
    k = int(success.sum())
    lo, hi = wilson_interval(k, n)

    L = [f"# Sweep `{sweep.name}`", ""]
    if sweep.description:
        L += [" ".join(sweep.description.split()), ""]
    L += [
        f"- spec: `{spec_arg}` (digest `{sweep.digest[:16]}`, so3control {__version__})",
        f"- scenario: `{base.name}`; controller `{base.controller.name}` (preset `{base.controller.preset}`); "
        f"{base.integrator}, dt = {base.dt:g} s, {base.duration:g} s, control {base.control}",
        f"- {n:,} trials, seed {sweep.seed}"
        + (f"; grid {' × '.join(f'`{k_}` ({len(v)})' for k_, v in sweep.grid)} × {sweep.repeats} repeats"
           if sweep.grid else ""),
    ]
    for p in sweep.params:
        args = ", ".join(f"{a} = {v!r}" for a, v in p.args.items())
        L.append(f"- `{p.key}` ~ {p.dist}({args})")
    L += [f"- success: not diverged and final error < {sweep.max_final_error_deg:g}° at t = {base.duration:g} s; "
          + ("settling band " + (f"{sweep.settle_threshold_deg:g}°" if sweep.settle_threshold_deg else
                                 "the simulator's default (2 % of the initial error, 0.1° within 5°)")), ""]

    L += ["## Success", "",
          f"**{k:,} of {n:,} trials succeed: {100 * k / n:.2f} %** "
          f"(95 % interval {100 * lo:.2f} – {100 * hi:.2f} %); "
          f"{int((status == 'diverged').sum())} diverged, {int((status == 'invalid').sum())} invalid, "
          f"{int(((status == 'ok') & ~success).sum())} ended outside the band.", ""]

    L += ["## Success against the initial error angle", "",
          "| initial error [deg] | trials | success | rate | median settling [s] | max settling [s] "
          "| max final error [deg] |",
          "|---|---:|---:|---:|---:|---:|---:|"]
    settle = _col(table, "settling_time")
    final = _col(table, "final_error_deg")
    bins = angle_bins(angle)
    for b_lo, b_hi, m in bins:
        label = f"{b_lo:g}" if b_lo == b_hi else f"{b_lo:g} – {b_hi:g}"
        L.append(f"| {label} | {int(m.sum()):,} | {int(success[m].sum()):,} | {100 * success[m].mean():.1f} % | "
                 f"{_fmt(_finite(np.median, settle[m]))} | {_fmt(_finite(np.max, settle[m]))} | "
                 f"{_fmt(_finite(np.max, final[m]))} |")
    L.append("")

    if sweep.grid:
        gp = _col(table, "grid_point").astype(int)
        keys = [key for key, _ in sweep.grid]
        L += ["## Success per grid point", "",
              "| " + " | ".join(md_cell(f"`{key}`") for key in keys) + " | trials | rate | median settling [s] |",
              "|" + "---|" * len(keys) + "---:|---:|---:|"]
        for g in range(int(gp.max()) + 1 if n else 0):
            m = gp == g
            vals = " | ".join(md_cell(_fmt(v)) for v in grid_point(sweep.grid, g))
            L.append(f"| {vals} | {int(m.sum())} | {100 * success[m].mean():.0f} % | "
                     f"{_fmt(_finite(np.median, settle[m]))} |")
        L.append("")

    L += _theorem_section(table, bins, has_onset)

    L += ["## Quantiles", "",
          "| metric | finite | " + " | ".join(f"{int(100 * q)} %" if 0 < q < 1 else ("min" if q == 0 else "max")
                                          for q in QUANTILES) + " |",
          "|---|---:|" + "---:|" * len(QUANTILES)]
    for name, label, needs_onset in METRICS:
        x = _col(table, name)
        if x is None or (needs_onset and not has_onset):
            continue
        xf = x[np.isfinite(x)]
        qs = np.quantile(xf, QUANTILES) if len(xf) else [math.nan] * len(QUANTILES)
        L.append(f"| {label} | {len(xf):,} | " + " | ".join(_fmt(float(q)) for q in qs) + " |")
    L += ["", "A settling time is missing (not finite) when the run ended outside the settling band.", ""]

    worst = worst_trials(table)
    trial = _col(table, "trial").astype(int)
    peak_name = "peak_error_after_onset_deg" if has_onset else "max_error_deg"
    peak = _col(table, peak_name)
    message = _col(table, "message")
    L += ["## Worst trials", "",
          "Failures first (by final error), then the successes slowest to settle.", "",
          "| trial | status | success | initial error [deg] | final error [deg] | settling [s] | "
          + ("peak error after the onset [deg]" if has_onset else "max error [deg]") + " | message |",
          "|---:|---|---|---:|---:|---:|---:|---|"]
    for i in worst:
        L.append(f"| {trial[i]} | {md_cell(str(status[i]))} | {'yes' if success[i] else 'no'} | {_fmt(angle[i], 5)} | "
                 f"{_fmt(final[i])} | {_fmt(settle[i])} | {_fmt(peak[i])} | {md_cell(str(message[i]))} |")
    L += ["", "Rerun one alone, with its full time series and figures:", "", "```"]
    L += [rerun_command(spec_arg, int(trial[i]), out) for i in worst]
    L += ["```", ""]

    if plots:
        figs = _figures(table, sweep, out / "figures", peak_name)
        L += ["## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in figs] + [""]

    path = out / "report.md"
    atomic_write_bytes(path, "\n".join(L).encode())
    if plots and (out / "sweep.json").exists():  # the page reads the sweep's results directory
        from so3control.apps import html

        html.build(out)
    return path


def _figures(table, sweep, fig_dir: Path, peak_name: str) -> list[Path]:
    # pyplot only here, and no backend chosen: fig.savefig writes a file on any backend (the CLI
    # selects Agg; a notebook or an application keeps its own).
    import matplotlib.pyplot as plt

    real_dir(fig_dir.parent, fig_dir.name)
    angle = _col(table, "initial_error_deg")
    success = _col(table, "success").astype(bool)
    final = _col(table, "final_error_deg")
    settle = _col(table, "settling_time")
    out = []

    def save(fig, name):
        fig.tight_layout()
        p = fig_dir / name
        save_figure(fig, p)
        plt.close(fig)
        out.append(p)

    small = 6 if len(angle) > 2000 else 12
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    ok, bad = success, ~success
    ax[0].scatter(angle[ok], np.maximum(final[ok], 1e-12), s=small, alpha=0.5, label="success", color="tab:blue")
    ax[0].scatter(angle[bad], np.maximum(np.nan_to_num(final[bad], nan=1e3), 1e-12), s=small * 2, alpha=0.8,
                  label="failure", color="tab:red")
    ax[0].axhline(sweep.max_final_error_deg, color="k", ls=":", lw=1, label="success threshold")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("initial error angle [deg]")
    ax[0].set_ylabel("final error [deg]")
    ax[0].legend(fontsize=8)
    m = np.isfinite(settle)
    ax[1].scatter(angle[m], settle[m], s=small, alpha=0.5, color="tab:blue")
    ax[1].set_xlabel("initial error angle [deg]")
    ax[1].set_ylabel("settling time [s]")
    bins = angle_bins(angle)
    centers = [0.5 * (lo + hi) for lo, hi, _ in bins]
    widths = [max(hi - lo, 4.0) * 0.9 for lo, hi, _ in bins]
    ax[2].bar(centers, [100 * success[m_].mean() for _, _, m_ in bins], width=widths, color="tab:green")
    ax[2].set_ylim(0, 105)
    ax[2].set_xlabel("initial error angle [deg]")
    ax[2].set_ylabel("success rate [%]")
    for a in ax:
        a.grid(True, alpha=0.3)
    save(fig, "error_vs_angle.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(settle[np.isfinite(settle)], bins=50, color="tab:blue")
    ax.set_xlabel("settling time [s]")
    ax.set_ylabel("trials")
    ax.set_title(f"{int((~np.isfinite(settle)).sum())} trials never settled", fontsize=9)
    ax.grid(True, alpha=0.3)
    save(fig, "hist_settling_time.png")

    peak = _col(table, peak_name)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(peak[np.isfinite(peak)], bins=50, color="tab:orange")
    ax.set_xlabel(("peak error after the disturbance onset" if peak_name.startswith("peak") else "max error")
                  + " [deg]")
    ax.set_ylabel("trials")
    ax.grid(True, alpha=0.3)
    save(fig, "hist_peak_error.png")

    if len(sweep.grid) == 2:
        (kx, vx), (ky, vy) = sweep.grid
        gp = _col(table, "grid_point").astype(int)
        rate = np.full((len(vy), len(vx)), np.nan)
        for g in range(len(vx) * len(vy)):
            i, j = divmod(g, len(vy))  # first key slowest
            m = gp == g
            if m.any():
                rate[j, i] = 100 * success[m].mean()
        fig, ax = plt.subplots(figsize=(1.2 * len(vx) + 3, 0.8 * len(vy) + 2))
        im = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
        for i in range(len(vx)):
            for j in range(len(vy)):
                if np.isfinite(rate[j, i]):
                    ax.text(i, j, f"{rate[j, i]:.0f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(vx)), [_fmt(v) for v in vx])
        ax.set_yticks(range(len(vy)), [_fmt(v) for v in vy])
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        fig.colorbar(im, ax=ax, label="success rate [%]")
        save(fig, "grid_success.png")
    return out
