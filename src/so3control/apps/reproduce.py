"""Reproduce the paper's simulation with both gain presets, test its four claims, and check the steps
of Theorem 1's proof (``monitor``, ``proof``): their times, the Lyapunov functions, the decay rate
against its bound, Levant's accuracy and the reaching times against k_o.

The claims, as measurable statements (EQUATIONS.md), with the criteria fixed before any run:

1. e_R converges to zero exponentially before the disturbance (Fig. 1): |e_R| over [9, 10] s is
   below 1e-4·|e_R(0)|, and log|e_R| is fitted by a straight line (R² ≥ 0.9) of negative slope
   from the first time |e_R| < ½|e_R(0)| until it reaches 1e-8 (round-off) or t = 10 s.
2. "hardly any performance degradation" after the disturbance starts (Fig. 1): the peak |e_R| over
   [10, 20] s is at most 1 % of |e_R(0)| (invisible on the paper's Fig. 1 scale).
3. tau and dtau/dt are continuous, no chattering (Figs. 2, 3): halving the step twice (dt/4), the
   largest step-to-step change of tau after the onset (t ≥ 10 s) shrinks like dt (ratio ≤ 0.35) and
   that of dtau/dt shrinks too (ratio ≤ 0.8; a jump would keep it constant, the cusps of
   sig(z, 3/7) give about 4^(-3/7) = 0.55). Over the whole run the start-up transient sets both
   changes, the same for either preset; after the onset the law answers the disturbance.
4. The differentiator's d̄ tracks d (Fig. 4): RMS(d̄ − d) over [12, 20] s (after the re-convergence
   transient of the onset) is at most 10 % of RMS(d).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

from so3control import _files
from so3control._text import jsonable as _jsonable
from so3control._text import md_row
from so3control.apps import proof
from so3control.components import monitor
from so3control.loop import metrics as M
from so3control.loop import scenario as sc

PRESETS = ("paper", "levant")
BOUND_SLACK = monitor.BOUND_SLACK  # ln Ψ above the bound of (34) still counted as holding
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
    # after the onset: over the whole run the start-up transient sets both jumps, the same for any
    # differentiator gains; after it the disturbance is what the law answers (and where it chatters)
    r_tau = fine["max_tau_jump_after_onset"] / coarse["max_tau_jump_after_onset"]
    r_dtau = fine["max_dtau_jump_after_onset"] / coarse["max_dtau_jump_after_onset"]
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
                    f"max step change of tau, dtau/dt after the onset: dt = {fine_dt:g} s vs {dt:g} s",
                    f"tau ×{r_tau:.3f}, dtau/dt ×{r_dtau:.3f} (max |Δdtau/dt| "
                    f"{coarse['max_dtau_jump_after_onset']:.3g} → {fine['max_dtau_jump_after_onset']:.3g} N·m/s)", c3),
        ClaimResult(4, "d̄ tracks d (Fig. 4)", "RMS(d̄ − d) on [12,20] s / RMS(d)",
                    f"{err / d_rms:.3g} ({err:.2e} N·m)", c4),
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


def reproduce(out_dir="results/reproduce", dt=None, progress=None, single=True) -> dict:
    """Run the paper's scenario with both presets, write figures, CSVs and ``report.md``; with
    ``single`` also the section "In single precision at 500 Hz" (``single_precision``: the C law
    exported and compiled, which needs a C compiler, gcc by default)."""
    from so3control.apps.plotting import paper_figures

    progress = progress or (lambda line: None)  # the library is silent; the CLI passes print
    output = _files.Output(out_dir, "reproduce")
    base = sc.load("paper")
    dt = dt or base.dt
    rows, summary, steps, tolerances = {}, {}, {}, {}
    for preset in PRESETS:
        scen = base.with_overrides({"controller.preset": preset})
        progress(f"[{preset}] running the paper scenario, dt = {dt:g} s ...")
        res = scen.run(dt=dt)
        fine = [res] + [scen.run(dt=dt / k, log_interval=scen.log_interval) for k in (2, 4)]
        res.to_csv(output.path(f"{preset}/timeseries.csv"))
        res.write_metrics(output.path(f"{preset}/metrics.json"))
        output.add(paper_figures(res, output.out / preset, title=f"preset {preset}"))
        rows[preset] = evaluate_claims(res, fine, dt)
        steps[preset] = theorem_steps(res)
        summary[preset] = {"claims": {c.number: bool(c.holds) for c in rows[preset]},
                           "gains": scen.controller.gains.as_dict(),
                           "status": res.message,
                           "theorem1": {k: v for k, v in res.loop_metrics.items() if k.startswith("proof_")}}
        tolerances = res.info.get("monitor", {})
    levant_scen = base.with_overrides({"controller.preset": "levant"})
    progress("[levant] Levant's accuracy against the step, and the reaching times against k_o ...")
    accuracy = proof.levant_accuracy(levant_scen)
    grid = proof.reaching_grid(levant_scen, dt=dt, duration=ONSET)
    theorem = {"tolerances": tolerances, "levant_accuracy": dataclasses.asdict(accuracy),
               "reaching_grid": dataclasses.asdict(grid), **{p: summary[p]["theorem1"] for p in PRESETS}}
    sp = single_precision(base, progress) if single else None
    if sp is not None:
        summary_sp = {f"{p} / {label}": {"claims": {c.number: bool(c.holds) for c in sp["claims"][p, label]},
                                         "status": sp["status"][p, label]}
                      for p in PRESETS for label, _ in SP_IMPLEMENTATIONS}
        output.write_text("single_precision.json", json.dumps(
            {"claims": summary_sp, "dhat_floor": {"periods": list(SP_PERIODS), **sp["floor"]}}, indent=2) + "\n")
    report = _report(rows, summary, base, dt, steps, tolerances, accuracy, grid, sp)
    output.write_text("report.md", report)
    output.write_text("claims.json", json.dumps(summary, indent=2) + "\n")
    output.write_text("theorem1.json", json.dumps(_jsonable(theorem), indent=2) + "\n")
    from so3control.apps import html

    output.add([html.build(output.out)])
    output.done()
    for preset in PRESETS:
        lm = summary[preset]["theorem1"]
        progress(f"{preset:7s} Theorem 1: t1, t2, t3 = {_f(lm['proof_t1'], 4)}, {_f(lm['proof_t2'], 4)}, "
                 f"{_f(lm['proof_t3'], 4)} s; Psi rate {_f(lm['proof_psi_rate'])} 1/s vs bound "
                 f"{_f(lm['proof_psi_rate_bound'])}; after the onset t1, t2, t3 = {_f(lm['proof_t1_after_onset'], 4)}, "
                 f"{_f(lm['proof_t2_after_onset'], 4)}, {_f(lm['proof_t3_after_onset'], 4)} s")
    progress(f"Levant's order of |d̄ − d|: {accuracy.sampled_order_mid:.2f} sampled (against d at mid-period), "
             f"{accuracy.continuous_order:.2f} continuous; theory {accuracy.theory:g}")
    progress(headline(summary, sp))
    return summary


SP_RATE_HZ = 500.0  # the Crazyflie's ATTITUDE_RATE
SP_FINE_RATE_HZ = 2000.0  # claim 3's refinement of the control period (×4)
SP_PERIODS = (5e-4, 1e-3, 2e-3)  # d̄'s accuracy floor against the control period [s]
# claim 1's fit stops at the round-off floor of |e_R|: 1e-8 in double; the law in float resolves e_R to
# about 1e-7 (float's 6e-8 relative on R's entries), so its fit is also shown stopped at 1e-6
SP_FLOAT_CRITERIA = dataclasses.replace(CRITERIA, fit_floor=1e-6)
SP_IMPLEMENTATIONS = (("Python double", {}),
                      ("C double", {"controller.implementation": "c", "controller.precision": "double"}),
                      ("C float", {"controller.implementation": "c", "controller.precision": "float"}))


def single_precision(base, progress=lambda line: None) -> dict:
    """The four claims with the law sampled at 500 Hz (integration step 1e-4 s), as the Python law in
    double and as the exported C law (``export``) in double and in float, both presets; and the
    accuracy floor of d̄ (max |d̄ − d(t + T/2)| over t ≥ 15 s, ``levant``) against the period T."""
    def sampled(preset, over, rate):
        return base.with_overrides({"controller.preset": preset, "simulation.control": "sampled",
                                    "simulation.control_rate_hz": rate, **over})

    claims, status, relaxed = {}, {}, {}
    for preset in PRESETS:
        for label, over in SP_IMPLEMENTATIONS:
            progress(f"[{preset}] {label} law sampled at {SP_RATE_HZ:g} Hz ...")
            res = sampled(preset, over, SP_RATE_HZ).run()
            fine = sampled(preset, over, SP_FINE_RATE_HZ).run()
            rows = evaluate_claims(res, [res, fine], 1.0 / SP_RATE_HZ)
            rows[2] = dataclasses.replace(
                rows[2], measure=f"max step change of tau, dtau/dt: T = {1e3 / SP_FINE_RATE_HZ:g} ms vs "
                                 f"{1e3 / SP_RATE_HZ:g} ms")
            claims[preset, label] = rows
            status[preset, label] = res.message
            relaxed[preset, label] = evaluate_claims(res, [res, fine], 1.0 / SP_RATE_HZ, SP_FLOAT_CRITERIA)[0]
    floor = {}
    for label, over in SP_IMPLEMENTATIONS:
        errs = []
        for T in SP_PERIODS:
            progress(f"[levant] d̄'s accuracy floor, {label}, T = {T:g} s ...")
            scen = sampled("levant", over, 1.0 / T)
            res = scen.run(log_interval=T)
            errs.append(proof._steady_error(res, scen.disturbance, 0.5 * T))
        floor[label] = errs
    return {"claims": claims, "status": status, "floor": floor, "claim1_float_floor": relaxed}


def headline(summary, sp) -> str:
    """The report's verdict in one sentence: which claims hold with each preset in continuous time,
    and which the law sampled at 500 Hz loses."""
    held = {p: [n for n, h in summary[p]["claims"].items() if h] for p in PRESETS}
    return (f"With the printed gains claims {_list(held['paper'])} hold; with Levant's gains claims "
            f"{_list(held['levant'])} hold{_sampled_headline(sp)}.")


def _sampled_headline(sp) -> str:
    """The headline's second half: which claims the law sampled at 500 Hz (as on a flight
    controller) loses, per preset and build, from the single-precision section's runs."""
    if sp is None:
        return " in continuous time (this run skipped the sampled, single-precision section)"
    labels = [label for label, _ in SP_IMPLEMENTATIONS]
    parts = []
    for p in PRESETS:
        lost = {label: [c.number for c in sp["claims"][p, label] if not c.holds] for label in labels}
        gains = "the printed gains" if p == "paper" else "Levant's gains"
        if not any(lost.values()):
            parts.append(f"with {gains} all four hold")
        elif all(v == lost[labels[0]] for v in lost.values()):
            parts.append(f"with {gains} {_claims(lost[labels[0]])} in every build ({', '.join(labels)})")
        else:
            parts.append(f"with {gains} " + ", ".join(f"{_claims(v)} in {label}" for label, v in lost.items() if v)
                         + ", the others hold")
    return (f" in continuous time. Sampled at {SP_RATE_HZ:g} Hz (\"In single precision at 500 Hz\" below), "
            + "; ".join(parts))


def _claims(nums) -> str:
    return f"claim{'s' if len(nums) > 1 else ''} {_list(nums)} fail{'' if len(nums) > 1 else 's'}"


def _single_precision_section(sp) -> list[str]:
    labels = [label for label, _ in SP_IMPLEMENTATIONS]
    L = ["## In single precision at 500 Hz", "",
         f"The paper's scenario with the law sampled at {SP_RATE_HZ:g} Hz (torque held between samples, the plant",
         "integrated by RK4 at 1e-4 s), as it runs on a flight controller: the Python law in double, and the",
         "law exported to C by `so3control export` (translated from the same Python, `so3control.apps.export`),",
         "compiled and run in the loop (`[controller] implementation = \"c\"`) in double and in float. In the",
         "float build every number the law sees and keeps (inputs, gains, its 12 states) is a float. Claim 3's",
         f"refinement is of the control period, {1e3 / SP_RATE_HZ:g} ms → {1e3 / SP_FINE_RATE_HZ:g} ms.", ""]
    for preset in PRESETS:
        L += [f"### `{preset}` gains", "", "| # | measure | " + " | ".join(labels) + " |",
              "|---|---|" + "---|" * len(labels)]
        for i in range(4):
            cells = []
            for label in labels:
                c = sp["claims"][preset, label][i]
                cells.append(f"{c.value} — **{'holds' if c.holds else 'does not hold'}**")
            L.append(md_row([str(i + 1), sp["claims"][preset, labels[0]][i].measure, *cells]))
        L.append("")
    L += ["### d̄'s accuracy floor, float against double", "",
          "max |d̄ − d(t + T/2)| over t ≥ 15 s [N·m], `levant` (sampled: d̄ at t_k estimates the disturbance over",
          "the coming hold; Levant's bound is ∝ L·T², see Theorem 1 above):", "",
          "| T [s] | " + " | ".join(labels) + " | float / double |", "|---:|" + "---:|" * (len(labels) + 1)]
    fl = sp["floor"]
    for k, T in enumerate(SP_PERIODS):
        ratio = fl[labels[2]][k] / fl[labels[0]][k]
        L.append(f"| {T:g} | " + " | ".join(f"{fl[label][k]:.3g}" for label in labels) + f" | {ratio:.2f} |")
    r = sp["claim1_float_floor"]
    def verdict(c):
        return f"{c.value} — {'holds' if c.holds else 'does not hold'}"

    L += ["", f"Claim 1 with its log-linear fit stopped at {SP_FLOAT_CRITERIA.fit_floor:g} (float's round-off floor "
          f"of |e_R|) instead of {CRITERIA.fit_floor:g} (double's): " + "; ".join(
              f"`{p}` " + ", ".join(f"{label}: {verdict(r[p, label])}" for label in labels) for p in PRESETS) + "."]
    held = {(p, label): [c.number for c in sp["claims"][p, label] if c.holds] for p in PRESETS for label in labels}
    same = all(held[p, labels[2]] == held[p, labels[0]] for p in PRESETS)
    only_1 = all(set(held[p, labels[0]]) - set(held[p, labels[2]]) <= {1}
                 and set(held[p, labels[2]]) <= set(held[p, labels[0]])
                 and (1 not in held[p, labels[0]] or r[p, labels[2]].holds) for p in PRESETS)
    orders = {label: proof._order(SP_PERIODS, fl[label]) for label in labels}
    L += ["", "Measured order of the floor in T: " + ", ".join(f"{label} {orders[label]:.2f}" for label in labels)
          + f". In float the floor stops falling as T² below about 2 ms: at {SP_PERIODS[0]:g} s it is "
          f"{fl[labels[2]][0]:.2g} N·m, {fl[labels[2]][0] / fl[labels[0]][0]:.1f}× the double one.", "",
          ("The same claims hold in float as in double for both presets: float32 does not break the law "
           "at 500 Hz." if same else
           "By the criteria as fixed for double, float32 changes which claims hold: " + "; ".join(
               f"`{p}` double {_list(held[p, labels[0]])}, float {_list(held[p, labels[2]])}" for p in PRESETS)
           + "." + (" Only claim 1's fit is affected, and it holds again with the fit stopped at float's "
                    "round-off floor: float32 bounds how far e_R falls (`levant`, max ‖e_R‖ on [9, 10] s / ‖e_R(0)‖: "
                    f"{sp['claims']['levant', labels[2]][0].value.split(';')[0]} in float, "
                    f"{sp['claims']['levant', labels[0]][0].value.split(';')[0]} in double), not how fast."
                    if only_1 else "")),
          "The C law in double reproduces the Python law's loop (the parity tests: the same operations in the",
          "same order), so the double and float C columns differ by single precision alone.", ""]
    return L


def _f(x, digits=3, unit="") -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}{unit}"


def _time(x) -> str:
    return "never (NaN)" if x is None or not math.isfinite(x) else f"{x:.4g} s"


def theorem_steps(res) -> list[tuple[str, str, str, str]]:
    """Theorem 1's steps on one run, from the monitor (``loop_metrics["proof_*"]``): rows of
    (step, measure, before the onset, after the onset), each cell a number with its verdict."""
    lm = res.loop_metrics
    onset = res.disturbance_onset
    rows = []

    def both(f):
        return f(""), f("_after_onset")

    def step1(sfx):
        t1 = lm[f"proof_t1{sfx}"]
        worst = lm[f"proof_max_d_error{sfx}"]
        if math.isfinite(t1):
            return f"t₁ = {_time(t1)} — **holds**"
        first = lm[f"proof_first_d_exceed{sfx}"] + (onset if sfx else 0.0)
        window = res.t >= onset if sfx else res.t < (onset if onset is not None else math.inf)
        d_max = float(np.linalg.norm(res.d[window], axis=1).max()) if window.any() else math.nan
        return (f"**fails**: |d̄ − d| > tol_d from t = {first:.6g} s on, never back below it; max |d̄ − d| = "
                f"{_f(worst)} N·m ({_f(worst / d_max if d_max > 0 else math.nan, 2)}× the largest |d|, "
                f"{_f(d_max)} N·m)")

    def step2(sfx):
        t2, frac = lm[f"proof_t2{sfx}"], lm[f"proof_V_o_increase_fraction{sfx}"]
        verdict = "**holds**" if math.isfinite(t2) else "**fails**"
        return (f"t₂ = {_time(t2)} — {verdict}; V_o rises {_f(100 * frac, 2, ' %')} of the time after t₁ "
                f"(max |s| {_f(lm[f'proof_max_s{sfx}'])})")

    def step3(sfx):
        t3 = lm[f"proof_t3{sfx}"]
        verdict = "**holds**" if math.isfinite(t3) else "**fails**"
        f1, f3 = lm[f"proof_psi_increase_fraction_after_t1{sfx}"], lm[f"proof_psi_increase_fraction_after_t3{sfx}"]
        return (f"t₃ = {_time(t3)} — {verdict}; Ψ rises {_f(100 * f1, 2, ' %')} of the time after t₁, "
                f"{_f(100 * f3, 2, ' %')} after t₃")

    def rate(sfx):
        r, b = lm[f"proof_psi_rate{sfx}"], lm[f"proof_psi_rate_bound{sfx}"]
        if not math.isfinite(r):
            return "– (no interval after t₃ in which Ψ is above its floor and the residual x1 negligible)"
        ex = lm[f"proof_psi_bound_excess{sfx}"]
        holds = ex <= BOUND_SLACK  # at every step, so the mean rate is ≥ the bound too (up to the slack)
        every = ("Ψ ≤ Ψ(t₃)e^(−∫k2 dt) at every step" if ex <= BOUND_SLACK else
                 f"Ψ exceeds Ψ(t₃)e^(−∫k2 dt) by up to a factor {math.exp(ex):.3g}")
        return (f"{r:.4g} 1/s against k2 = {b:.4g} 1/s (min {_f(lm[f'proof_k2_min{sfx}'], 4)}); {every} — "
                f"**{'holds' if holds else 'fails'}**")

    rows.append(("1. d̄ → d in finite time t₁ (15)", "first time after which |d̄ − d| ≤ tol_d", *both(step1)))
    rows.append(("2. s → 0 in finite time t₂; V_o (28) decreases after t₁", "… |s| ≤ tol_s; V_o rising",
                 *both(step2)))
    rows.append(("3. x1 → 0 in finite time t₃ on s = 0 (31)", "… |x1| ≤ tol_x1; Ψ rising", *both(step3)))
    rows.append(("3. then dΨ/dt ≤ −k2 Ψ, k2 = k1 λmin(J⁻¹)(2 − Ψ) (34)", "decay rate of Ψ over [t₃, t_f], "
                 "t_f: the last step with Ψ above its floor and the residual x1 negligible", *both(rate)))
    return rows


def _theorem_section(steps, tolerances, accuracy, grid) -> list[str]:
    L = ["## Theorem 1, step by step", "",
         "The monitor in the compiled loop (`so3control.components.monitor`) follows, at every integration step, the",
         "three steps of the proof: (1) the differentiator (15) estimates d in finite time t₁, (2) the",
         "states reach s = 0 of (16) in finite time t₂ while V_o = Σ ½s² + d̃² (28) decreases, (3) on s = 0",
         "x1 reaches 0 in finite time t₃, then Ψ decays at a rate of at least k2 = k1 λmin(J⁻¹)(2 − Ψ)",
         "((33)-(34) as corrected). A time t_i is the first after which the quantity stays below its",
         "tolerance to the end of the window: before the onset (t = 0 … 10 s), and after it (re-convergence,",
         "counted from t = 10 s). “rises”: V_o or Ψ larger than one step earlier while above its floor.",
         "",
         "Tolerances (the defaults at dt, `monitor.default_tolerances`: 20× or more the steady errors the",
         f"integration resolves, ∝ L·dt²): tol_d = {_f(tolerances.get('tol_d'))} N·m, tol_s = "
         f"{_f(tolerances.get('tol_s'))}, tol_x1 = {_f(tolerances.get('tol_x1'))} N·m·s, Ψ floor "
         f"{_f(tolerances.get('psi_floor'))}; k1 λmin(J⁻¹) = {_f(tolerances.get('k2_gain'))} 1/s.",
         ""]
    for preset in PRESETS:
        L += [f"### `{preset}` gains", "", "| step | measure | before the onset | after the onset (from t = 10 s) |",
              "|---|---|---|---|"]
        L += [md_row(row) for row in steps[preset]]
        L.append("")
    L += ["Before the onset d = 0 and d̄ stays within tol_d from the start (t₁ = 0), so step 1 is trivial",
          "there; the test of step 1 is the re-convergence after the onset. Where the rate after the onset is",
          "missing, Ψ had fallen below its floor before t₃ (it decays while x1 is still settling), or the x1 the",
          "integration leaves changes dΨ/dt by more than 0.1 % of the bound (`monitor.RESIDUAL_RATIO`).", "",
          "With the printed gains the differentiator's last state moves at most k_c·L = 0.01 per second, so once",
          "d = 0.1 sin(πt) starts step 1 fails for good, and steps 2 and 3, which assume d̃ = 0, fail with it;",
          "before the onset (d = 0) the three steps hold for both presets. With Levant's gains all three",
          "steps hold again after a re-convergence transient (the jump of dd/dt at the onset).",
          "", "Figure: `<preset>/theorem1.png` (|d̄ − d|, |s|, |x1|, Ψ on a log scale, t₁, t₂, t₃ marked, the",
          "bound of (34) beside Ψ).", ""]
    a = accuracy
    L += ["### Levant's accuracy", "",
          "Levant (2003) bounds the steady error of an n-th order differentiator's estimate of the i-th",
          "derivative by μ_i L τ^(n−i+1) at sampling period τ; d̄ estimates the first derivative of x1 (less",
          "the known input x2) with n = 2, so |d̄ − d| = O(τ²). Measured: max |d̄ − d| over t ≥ 15 s, `levant`.",
          "", r"| setting | step [s] | max \|d̄ − d\| [N·m] | measured order | theory |", "|---|---|---|---:|---:|"]
    for name, xs, es, order in (("sampled control at period T, against d(t_k)", a.periods, a.sampled_error,
                                 a.sampled_order),
                                ("sampled control at period T, against d(t_k + T/2)", a.periods, a.sampled_error_mid,
                                 a.sampled_order_mid),
                                ("continuous time, RK4 step h", a.steps, a.continuous_error, a.continuous_order)):
        L.append(f"| {name} | {', '.join(f'{x:g}' for x in xs)} | {', '.join(f'{e:.3g}' for e in es)} | "
                 f"{order:.2f} | {a.theory:g} |")
    L += ["", "Sampled, the law's state advances by one Euler step per period, so d̄ at a sample estimates the",
          "disturbance over the coming hold, d(t_k + T/2): against d(t_k) a first-order lead ½T|ḋ| dominates",
          "(order 1); against d at mid-period the differentiator's own error has Levant's order 2. In",
          "continuous time the integration step plays the part of the sampling period (the sign function",
          "switches once per step) and the order is 2 too.", ""]
    g = grid
    L += ["### Reaching times against k_o", "",
          "`levant`, before the onset (d = 0), t₂ and t₃ from the monitor:", "",
          "| k_o | " + " | ".join(f"{k:g}" for k in g.k_o) + " |", "|---|" + "---:|" * len(g.k_o),
          "| t₂ [s] | " + " | ".join(_f(x, 4) for x in g.t2) + " |",
          "| t₃ [s] | " + " | ".join(_f(x, 4) for x in g.t3) + " |",
          "| t₃ − t₂ [s] | " + " | ".join(_f(b - a_, 3) for a_, b in zip(g.t2, g.t3)) + " |", "",
          f"Log-log slope over the finite points: t₂ ∝ k_o^{g.t2_exponent:.2f}; t₃ − t₂ ∝ "
          f"k_o^{g.manifold_exponent:.2f}, against −b/a = {g.theory_manifold_exponent:.3f} from (31): on s = 0,",
          "dx1/dt = −sig(k_o x1, b/a) reaches 0 in |x1(t₂)|^(1−b/a) / ((1 − b/a) k_o^(b/a)). Larger k_o reaches",
          "the manifold and then x1 = 0 sooner, as the theory says; the reaching time to s = 0 has no closed",
          "form here (s(0) = sig(z, a/b) + k_o x1 grows with k_o too).", ""]
    return L


def _report(rows, summary, base, dt, steps, tolerances, accuracy, grid, sp=None) -> str:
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
        lines.append(md_row([str(a.number), a.statement, a.measure, mark(a), mark(b)]))
    lines += [
        "",
        headline(summary, sp),
        "",
        "Criteria (fixed before the runs; see `so3control.apps.reproduce`):",
        "1. max |e_R| on [9, 10] s < 1e-4·|e_R(0)|, and a log-linear fit of |e_R| from the first time it is",
        "   below ½|e_R(0)| until 1e-8 has R² ≥ 0.9 and a negative slope;",
        "2. peak |e_R| on [10, 20] s ≤ 1 % of |e_R(0)|;",
        "3. over a 4× step refinement the largest step-to-step change of τ after the onset shrinks by",
        "   ≤ 0.35 (τ is Lipschitz) and that of dτ/dt by ≤ 0.8 (no jumps; cusps of sig(z, 3/7) are",
        "   expected); after the onset, because over the whole run the start-up transient sets both",
        "   changes whatever the differentiator's gains;",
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
        lines[-1] += ", theorem1.png"
    lines += [""] + _theorem_section(steps, tolerances, accuracy, grid)
    if sp is not None:
        lines += _single_precision_section(sp)
    lines += ["", "## Errata of the paper", "", ERRATA, ""]
    return "\n".join(lines)


def _list(nums) -> str:
    if not nums:
        return "none"
    nums = [str(n) for n in nums]
    return ", ".join(nums[:-1]) + (" and " if len(nums) > 1 else "") + nums[-1]
