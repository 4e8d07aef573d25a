"""``report.md`` of a tuning run and its figures, from the studies' results alone.

Figures per controller: the objective of every candidate and the best so far (``LABEL_history.png``),
the Pareto front with several objectives (``LABEL_pareto.png``), which gains matter (Optuna's
PED-ANOVA importance over the feasible candidates, ``LABEL_importance.png``), and the validation:
the objective metric per fresh sample, start against tuned (``LABEL_validation.png``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from so3control._files import atomic_write_bytes, save_figure
from so3control._text import fmt, md_row
from so3control.apps.tune.spec import Tune


def _fmt(v) -> str:
    return fmt(v, 4)


def _default_preset(st) -> str:
    from so3control.components.controllers import controller_class

    return controller_class(st.space.controller_type).DEFAULT_PRESET


def importances(tune: Tune, cands: list[dict], st) -> dict[str, float]:
    """Optuna's PED-ANOVA importance of each free gain for the first objective, over the feasible
    candidates only (the penalty told for the others would dominate it); {} when too few."""
    import optuna

    ok = [c for c in cands if c["status"] == "ok"]
    if len(ok) < 4 or len(st.space.gains) < 2:
        return {}
    tmp = optuna.create_study(direction=tune.objectives[0].direction)
    dists = st.space.distributions()
    for c in ok:
        params = {}
        for g in st.space.gains:
            params[g.key] = g.encode({**st.space.start_gains(), **c["gains"]})
        tmp.add_trial(optuna.trial.create_trial(params=params, distributions=dists, value=c["objective"][0]))
    try:
        # PED-ANOVA: Optuna's importance that needs no scikit-learn (fANOVA does)
        return optuna.importance.get_param_importances(tmp, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
    except Exception:  # noqa: BLE001 - importance is a diagnostic; the report says it is missing
        return {}


def _figures(tune: Tune, out: Path, r: dict, imp: dict) -> list[str]:
    import matplotlib.pyplot as plt

    st, cands = r["study"], r["candidates"]
    slug, names = st.slug, []
    o = tune.objectives[0]
    n = np.array([c["number"] for c in cands])
    y = np.array([c["objective"][0] if c["objective"] else math.nan for c in cands], float)
    ok = np.array([c["status"] == "ok" for c in cands])
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    if ok.any():
        ax.plot(n[ok], y[ok], ".", color="C0", label="feasible candidate")
        best = np.fmin.accumulate(np.where(ok, y, np.nan) if o.direction == "minimize" else -np.where(ok, y, np.nan))
        ax.step(n, best if o.direction == "minimize" else -best, where="post", color="C3", label="best so far")
    if (~ok).any():
        bad = np.where(np.isfinite(y), y, np.nanmax(y[ok]) if ok.any() else 1.0)
        ax.plot(n[~ok], bad[~ok], "x", color="0.6", label="infeasible (its value, if any)")
    start = [c for c in cands if c["start"]]
    if start and math.isfinite(start[0]["objective"][0] if start[0]["objective"] else math.nan):
        ax.axhline(start[0]["objective"][0], color="C2", ls="--", lw=1, label="start")
    ax.set_xlabel("candidate")
    ax.set_ylabel(o.label)
    if ok.any() and np.all(y[ok] > 0):
        ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title(f"{st.label}: best value against candidates")
    fig.tight_layout()
    save_figure(fig, out / f"{slug}_history.png")
    plt.close(fig)
    names.append(f"{slug}_history.png")
    if r["front"] and len(tune.objectives) >= 2:
        fig, ax = plt.subplots(figsize=(5.2, 4.0))
        pts = np.array([c["objective"][:2] for c in cands if c["status"] == "ok"], float)
        fp = np.array([c["objective"][:2] for c in r["front"]], float)
        ax.plot(pts[:, 0], pts[:, 1], ".", color="0.7", label="feasible")
        ax.plot(fp[:, 0], fp[:, 1], "o-", color="C0", label="Pareto front")
        ax.plot(*r["best"]["objective"][:2], "*", ms=14, color="C3", label="chosen")
        ax.set_xlabel(tune.objectives[0].label)
        ax.set_ylabel(tune.objectives[1].label)
        ax.legend(fontsize=8)
        fig.tight_layout()
        save_figure(fig, out / f"{slug}_pareto.png")
        plt.close(fig)
        names.append(f"{slug}_pareto.png")
    if imp:
        fig, ax = plt.subplots(figsize=(5.2, 0.5 + 0.4 * len(imp)))
        keys = list(imp)[::-1]
        ax.barh(keys, [imp[k] for k in keys], color="C0")
        ax.set_xlabel(f"PED-ANOVA importance for {o.label}")
        fig.tight_layout()
        save_figure(fig, out / f"{slug}_importance.png")
        plt.close(fig)
        names.append(f"{slug}_importance.png")
    v = r.get("validation") or {}
    if v:
        fig, ax = plt.subplots(figsize=(5.2, 3.6))
        a = np.asarray(v["start"]["per_sample"][o.metric], float)
        b = np.asarray(v["tuned"]["per_sample"][o.metric], float)
        ax.boxplot([a[np.isfinite(a)], b[np.isfinite(b)]])
        ax.set_xticks([1, 2], ["start", "tuned"])
        ax.set_ylabel(o.metric)
        if np.all(np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)]]) > 0):
            ax.set_yscale("log")
        ax.set_title(f"validation: {v['samples']} fresh sample(s) per scenario")
        fig.tight_layout()
        save_figure(fig, out / f"{slug}_validation.png")
        plt.close(fig)
        names.append(f"{slug}_validation.png")
    return names


def write_report(tune: Tune, out, results: list[dict], spec_arg: str, plots: bool = True) -> Path:
    out = Path(out)
    lines = [f"# Tuning `{tune.name}`", "", " ".join(tune.description.split()), "",
             f"Command: `so3control tune {spec_arg} --out {out} --trials {tune.trials}`. "
             f"Sampler `{tune.sampler}`, {tune.trials} candidates "
             f"per controller in batches of {tune.batch} (seed {tune.seed}); every candidate runs on the same "
             f"{tune.samples} sample(s) of each scenario (common random numbers); the validation uses "
             f"{tune.validation_samples} fresh samples the search never saw.", "",
             "Objective(s): " + "; ".join(f"{o.direction} {o.label}" for o in tune.objectives) + ".",
             "Constraints: " + "; ".join((["no divergence on any sample"] if tune.no_divergence else [])
                                        + [c.label for c in tune.constraints]) + ".", ""]
    for r in results:
        st, cands = r["study"], r["candidates"]
        lines += [f"## {st.label}", "",
                  f"`{st.space.controller_type}` from preset `{st.space.preset or _default_preset(st)}`; scenarios: "
                  + ", ".join(c.label for c in st.cases) + ". Free gains: "
                  + "; ".join(g.describe() for g in st.space.gains) + ".", ""]
        counts = {}
        for c in cands:
            counts[c["status"]] = counts.get(c["status"], 0) + 1
        lines.append(f"{len(cands)} candidates: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ".")
        best = r["best"]
        if best is None:
            lines += ["", "No candidate met every constraint: widen the bounds or relax the constraints.", ""]
            continue
        lines += ["", f"Chosen: {r['rule']} (candidate {best['number']}).", ""]
        start = st.space.start_gains()
        lines += ["| gain | start | tuned |", "|---|---|---|"]
        for g in st.space.gains:
            for n in g.names:
                lines.append(md_row([n, _fmt(float(start[n])), _fmt(float(best['gains'][n]))]))
        v = r.get("validation") or {}
        if v:
            lines += ["", f"### Validation on {v['samples']} fresh sample(s) per scenario (samples "
                      f"{v['first_sample']} .. {v['first_sample'] + v['samples'] - 1})", "",
                      "| measure | start | tuned |", "|---|---|---|",
                      md_row(["status", f"{v['start']['status']} {v['start']['message']}",
                              f"{v['tuned']['status']} {v['tuned']['message']}"])]
            for i, o in enumerate(tune.objectives):
                lines.append(md_row([o.label, _fmt(v['start']['objective'][i]), _fmt(v['tuned']['objective'][i])]))
            keys = [k for k in v["tuned"]["metrics"] if k.startswith("mean(") or k.startswith("max(")]
            keys = [k for k in keys if k not in {o.label for o in tune.objectives}]
            show = [k for k in keys if any(m in k for m in ("settling_time", "rms_error", "peak_error_after",
                                                             "max_abs_tau", "final_error", "dhat_error_ratio",
                                                             "rotor_saturation"))]
            for k in show:
                lines.append(md_row([k, _fmt(v['start']['metrics'].get(k)), _fmt(v['tuned']['metrics'].get(k))]))
            if v["tuned"].get("broken"):
                lines += ["", "**On the validation samples the tuned gains break the spec's constraint(s):** "
                          + "; ".join(v["tuned"]["broken"]) + " (the search met them on its own samples: "
                          "tighten the constraint, or raise `samples` so the search sees more of the spread)."]
            o = tune.objectives[0]
            a = np.asarray(v["start"]["per_sample"][o.metric], float)
            b = np.asarray(v["tuned"]["per_sample"][o.metric], float)
            both = np.isfinite(a) & np.isfinite(b)
            better = (b[both] < a[both]) if o.direction == "minimize" else (b[both] > a[both])
            if both.any():
                lines += ["", f"The tuned gains give a better {o.metric} than the start on {int(better.sum())} of "
                          f"{int(both.sum())} validation runs."]
        if "claims" in r:
            lines += ["", "### Claims 2 and 4 of `so3control reproduce` (paper scenario, dt = 1e-4 s)", "",
                      "| claim | measure | start | tuned |", "|---|---|---|---|"]
            for k in sorted(r["claims"]["tuned"]):
                a, b = r["claims"]["start"][k], r["claims"]["tuned"][k]
                mark = lambda c: f"{c['value']} — **{'holds' if c['holds'] else 'does not hold'}**"  # noqa: E731
                lines.append(md_row([f"{k}. {b['statement']}", b["measure"], mark(a), mark(b)]))
        imp = importances(tune, cands, st)
        if imp:
            lines += ["", "Which gains matter (PED-ANOVA importance for the first objective, feasible candidates): "
                      + ", ".join(f"{k} {v:.2f}" for k, v in imp.items()) + "."]
        if r["front"]:
            lines += ["", f"Pareto front ({len(r['front'])} points, all in `pareto.toml`):", "",
                      md_row(["candidate"] + [o.label for o in tune.objectives]),
                      "|---|" + "---|" * len(tune.objectives)]
            for c in r["front"]:
                mark = " (chosen)" if c["number"] == best["number"] else ""
                lines.append(f"| {c['number']}{mark} | " + " | ".join(_fmt(x) for x in c["objective"]) + " |")
        if plots:
            lines += [""] + [f"![{n}]({n})" for n in _figures(tune, out, r, imp)]
        lines.append("")
    best = ("`best.toml` (the tuned controller), " if any(r["best"] is not None for r in results)
            else "no `best.toml` (no feasible candidate), ")
    lines += [f"Files: {best}`trials.parquet` (every candidate), `validation.json`, "
              "`study.db` (the Optuna study; the same command resumes it)."]
    path = out / "report.md"
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode(), durable=False)
    if plots:
        from so3control.apps import html

        html.build(out)
    return path
