"""Reproduce the paper's simulation with both gain presets and test its four claims.

The claims, as measurable statements (EQUATIONS.md), with the criteria fixed before any run:

1. e_R converges to zero exponentially before the disturbance (Fig. 1): |e_R| over [9, 10] s is
   below 1e-4·|e_R(0)|, and log|e_R| is fitted by a straight line (R² ≥ 0.9) of negative slope
   from the first time |e_R| < ½|e_R(0)| until it reaches 1e-8 (round-off) or t = 10 s.
2. "hardly any performance degradation" after the disturbance starts (Fig. 1): the peak |e_R| over
   [10, 20] s is at most 1 % of |e_R(0)| (invisible on the paper's Fig. 1 scale).
3. tau and dtau/dt are continuous, no chattering (Figs. 2, 3): halving the step twice (dt/4), the
   largest step-to-step change of tau shrinks like dt (ratio ≤ 0.35) and that of dtau/dt shrinks too
   (ratio ≤ 0.8; a jump would keep it constant, the cusps of sig(z, 3/7) give about 4^(-3/7) = 0.55).
4. The differentiator's d̄ tracks d (Fig. 4): RMS(d̄ − d) over [12, 20] s (after the re-convergence
   transient of the onset) is at most 10 % of RMS(d).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from so3control import metrics as M
from so3control import scenario as sc

PRESETS = ("paper", "levant")
ONSET = 10.0


@dataclass(frozen=True)
class Criteria:
    """The claims' pass criteria (the module docstring), fixed before any run; the tests import them."""

    late_window: tuple[float, float] = (9.0, ONSET)  # 1: [s]
    late_ratio: float = 1e-4  # 1: max |e_R| on late_window < late_ratio · |e_R(0)|
    fit_start_ratio: float = 0.5  # 1: fit from the first time |e_R| < fit_start_ratio · |e_R(0)|
    fit_floor: float = 1e-8  # 1: ... until |e_R| < fit_floor (round-off) or the onset
    min_r2: float = 0.9  # 1: R² of the log-linear fit
    peak_ratio: float = 0.01  # 2: peak |e_R| after the onset ≤ peak_ratio · |e_R(0)|
    tau_jump_ratio: float = 0.35  # 3: max step change of tau at dt/4 over that at dt
    dtau_jump_ratio: float = 0.8  # 3: the same for dtau/dt
    estimate_from: float = 12.0  # 4: [s] window start, after the onset's re-convergence
    estimate_ratio: float = 0.1  # 4: RMS(d̄ − d) ≤ estimate_ratio · RMS(d)


CRITERIA = Criteria()


@dataclass
class ClaimResult:
    number: int
    statement: str
    measure: str
    value: str
    holds: bool


def evaluate_claims(res, fine_runs, dt, criteria: Criteria = CRITERIA) -> list[ClaimResult]:
    """The four claims on a run ``res`` at step ``dt``; ``fine_runs`` = [the run at dt, ..., the run at
    dt/4] for claim 3 (only the first and the last are compared)."""
    c = criteria
    t = res.t
    eR = np.linalg.norm(res.e_R, axis=1)
    e0 = eR[0]
    # 1. exponential convergence before the onset
    late = M.max_abs(t, eR, c.late_window)
    start = t[np.argmax(eR < c.fit_start_ratio * e0)]
    below = np.nonzero((eR < c.fit_floor) & (t > start))[0]
    stop = min(t[below[0]] if len(below) else ONSET, ONSET)
    m = (t >= start) & (t <= stop)
    slope, icpt = np.polyfit(t[m], np.log(eR[m]), 1)
    fit = slope * t[m] + icpt
    ss = np.sum((np.log(eR[m]) - np.log(eR[m]).mean()) ** 2)
    r2 = 1.0 - np.sum((np.log(eR[m]) - fit) ** 2) / ss if ss > 0 else float("nan")
    c1 = late < c.late_ratio * e0 and r2 >= c.min_r2 and slope < 0
    # 2. degradation after the onset
    peak = M.max_abs(t, eR, (ONSET, None))
    c2 = peak <= c.peak_ratio * e0
    # 3. continuity under step refinement
    coarse, fine = fine_runs[0].loop_metrics, fine_runs[-1].loop_metrics
    r_tau = fine["max_tau_jump"] / coarse["max_tau_jump"]
    r_dtau = fine["max_dtau_jump"] / coarse["max_dtau_jump"]
    c3 = r_tau <= c.tau_jump_ratio and r_dtau <= c.dtau_jump_ratio
    # 4. estimation
    d_rms = M.rms(t, res.d, (c.estimate_from, None))
    err = M.estimation_error_rms(t, res.d, res.dhat, (c.estimate_from, None))
    c4 = err <= c.estimate_ratio * d_rms
    fine_dt = fine_runs[-1].info["dt"]
    return [
        ClaimResult(1, "e_R → 0 exponentially before the disturbance (Fig. 1)",
                    "max ‖e_R‖ on [9,10] s / ‖e_R(0)‖; log-linear fit rate, R²",
                    f"{late / e0:.2e}; {-slope:.2f} 1/s, R² = {r2:.3f}", c1),
        ClaimResult(2, "hardly any degradation after the disturbance starts (Fig. 1)",
                    "peak ‖e_R‖ on [10,20] s / ‖e_R(0)‖ (angle)",
                    f"{peak / e0:.2e} ({math.degrees(math.asin(min(peak, 1.0))):.3g}°)", c2),
        ClaimResult(3, "tau and dtau/dt continuous, no chattering (Figs. 2, 3)",
                    f"max step change of tau, dtau/dt: dt = {fine_dt:g} s vs {dt:g} s",
                    f"tau ×{r_tau:.3f}, dtau/dt ×{r_dtau:.3f} "
                    f"(max ‖Δdtau/dt‖ {coarse['max_dtau_jump']:.3g} → {fine['max_dtau_jump']:.3g} N·m/s)", c3),
        ClaimResult(4, "d̄ tracks d (Fig. 4)", "RMS(d̄ − d) on [12,20] s / RMS(d)",
                    f"{err / d_rms:.3f} ({err:.2e} N·m)", c4),
    ]


ERRATA = """| where | printed | correct |
|---|---|---|
| (35) R_d | a matrix with det 0.75, not a rotation | its nearest rotation (SVD polar factor), a 38.2° rotation; the raw matrix is rejected unless `project = true` |
| (4) | Ψ = ½[I − R_dᵀR] | Ψ = ½ tr(I − R_dᵀR) |
| (8) | Ψ̇ = e_R e_Ω | a dot product, e_R · e_Ω |
| (13) f_o, 5th term | J[J⁻¹(hat(−Ω) × JΩ)]R_cΩ_d | J hat(J⁻¹(−Ω × JΩ)) R_c Ω_d |
| (13) f_τ | … − Ω × M | … − Ω × τ |
| (14), (19) | f_M; J(hat(J⁻¹) d̄) | f_τ; J hat(J⁻¹ d̄) R_c Ω_d |
| (33)–(34) | Ψ̇ = −J⁻¹k1 e_R² | Ψ̇ = −k1 e_Rᵀ J⁻¹ e_R ≤ −(k1/λmax(J)) \\|e_R\\|² |
| (36) | k_b = k_c = 0.01 | the differentiator's last state moves at most k_c·L = 0.01 per second while \\|d̈\\| reaches 0.99, so d̄ cannot follow d = 0.1 sin(πt); Levant's (k_a, k_b, k_c) = (2, 1.5, 1.1) can |

The implementation regroups (12)-(13) as d f_s/dt = G + H dΩ/dt (f_o = G − H J⁻¹(Ω × JΩ),
f_τ = H J⁻¹ τ, f_d = H J⁻¹ d), checked against finite differences in the tests."""


def reproduce(out_dir="results/reproduce", dt=None, progress=print) -> dict:
    """Run the paper's scenario with both presets, write figures, CSVs and ``report.md``."""
    from so3control.plotting import paper_figures

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = sc.load("paper")
    dt = dt or base.dt
    rows, summary = {}, {}
    for preset in PRESETS:
        scen = base.with_overrides({"controller.preset": preset})
        progress(f"[{preset}] running the paper scenario, dt = {dt:g} s ...")
        res = scen.run(dt=dt)
        fine = [res] + [scen.run(dt=dt / k, log_interval=scen.log_interval) for k in (2, 4)]
        d = out / preset
        d.mkdir(exist_ok=True)
        res.to_csv(d / "timeseries.csv")
        res.write_metrics(d / "metrics.json")
        paper_figures(res, d, title=f"preset {preset}")
        rows[preset] = evaluate_claims(res, fine, dt)
        summary[preset] = {"claims": {c.number: bool(c.holds) for c in rows[preset]}, "gains": scen.controller.gains.as_dict(),
                           "status": res.message}
    report = _report(rows, summary, base, dt)
    (out / "report.md").write_text(report)
    (out / "claims.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _report(rows, summary, base, dt) -> str:
    lines = [
        "# Reproduction of the paper's simulation",
        "",
        "Scenario `paper` (`so3control show paper`): J = diag(0.1, 0.1, 0.15) kg·m², R0 = I, R_d = nearest",
        "rotation to (35) (38.2°), Ω(0) = 0, τ(0) = 0, d = 0.1 sin(πt) N·m on every axis from t = 10 s,",
        f"20 s, RK4 (RKMK on SO(3)) at dt = {dt:g} s, controller in continuous time.",
        "",
        "Gains: k1 = 1.2, k_o = 8, a = 11, b = 7, ξ = 0.5, L = 1 for both; the differentiator gains",
        "(k_a, k_b, k_c) are (2.5, 0.01, 0.01) as printed in (36) for `paper` and Levant's standard",
        "(2, 1.5, 1.1) for `levant`.",
        "",
        "## The four claims",
        "",
        "| # | claim | measure | `paper` gains | `levant` gains |",
        "|---|---|---|---|---|",
    ]
    for i in range(4):
        a, b = rows["paper"][i], rows["levant"][i]
        mark = lambda c: f"{c.value} — **{'holds' if c.holds else 'does not hold'}**"  # noqa: E731
        lines.append(f"| {a.number} | {a.statement} | {a.measure} | {mark(a)} | {mark(b)} |")
    held = {p: [n for n, h in summary[p]["claims"].items() if h] for p in PRESETS}
    lines += [
        "",
        f"With the printed gains claims {_list(held['paper'])} hold; with Levant's gains claims "
        f"{_list(held['levant'])} hold.",
        "",
        "Criteria (fixed before the runs; see `so3control.reproduce`):",
        "1. max |e_R| on [9, 10] s < 1e-4·|e_R(0)|, and a log-linear fit of |e_R| from the first time it is",
        "   below ½|e_R(0)| until 1e-8 has R² ≥ 0.9 and a negative slope;",
        "2. peak |e_R| on [10, 20] s ≤ 1 % of |e_R(0)|;",
        "3. over a 4× step refinement the largest step-to-step change of τ shrinks by ≤ 0.35 (τ is",
        "   Lipschitz) and that of dτ/dt by ≤ 0.8 (no jumps; cusps of sig(z, 3/7) are expected);",
        "4. RMS(d̄ − d) on [12, 20] s ≤ 10 % of RMS(d).",
        "",
        "Results after the transient depend on round-off through the differentiator's sign function:",
        "compare runs by these bands, not digit by digit.",
        "",
        "## Figures",
        "",
    ]
    for p in PRESETS:
        lines.append(f"- `{p}/`: fig1_e_R.png, fig2_tau.png, fig3_dtau.png, fig4_dhat.png, error_angle.png, "
                     "timeseries.csv, metrics.json")
    lines += ["", "## Errata of the paper", "", ERRATA, ""]
    return "\n".join(lines)


def _list(nums) -> str:
    if not nums:
        return "none"
    nums = [str(n) for n in nums]
    return ", ".join(nums[:-1]) + (" and " if len(nums) > 1 else "") + nums[-1]
