"""What a finished study leaves in DIR: the table of candidates, the chosen gains (best.toml), the
Pareto front, the validation on fresh samples, then the report.

    DIR/trials.parquet    every candidate: controller, number, status, message, its free gains
                          (gain.NAME), its objective values, its aggregated metrics (mean(...), max(...))
    DIR/best.toml         one controller: a whole scenario (the spec's first, with its draws' base)
                          whose [controller] table holds the tuned gains, so `so3control run`,
                          a sweep's `scenario = ".../best.toml"`, `Scenario.load` and
                          `so3control compare SUITE --tuned DIR` use it as it is; several
                          controllers: their [[controller]] tables (label, type, preset, gains), as
                          in a suite, and DIR/LABEL/best.toml for each
    DIR/pareto.toml       several objectives: every point of the front, the chosen one marked
    DIR/validation.json   best gains against the start on the validation samples
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import tomli_w

from so3control._text import jsonable as _jsonable
from so3control.apps.sweep.storage import atomic_write_bytes, atomic_write_table, real_dir
from so3control.apps.tune import evaluate as ev
from so3control.apps.tune.spec import StudySpec, Tune
from so3control.apps.tune.study import told


def candidates(study, st: StudySpec) -> list[dict]:
    """One dict per told trial of a study, by number."""
    out = []
    for t in sorted(told(study), key=lambda t: t.number):
        ua = t.user_attrs
        out.append({"number": t.number, "start": bool(ua.get("start", False)), "status": ua.get("status", "fail"),
                    "message": ua.get("message", ""), "gains": ua.get("gains", st.space.decode(t.params)),
                    "objective": [math.nan if v is None else v for v in ua.get("objective", [])],
                    "metrics": {k: math.nan if v is None else v for k, v in ua.get("metrics", {}).items()}})
    return out


def pareto_front(points: np.ndarray, directions) -> np.ndarray:
    """Indices of the non-dominated rows of ``points`` (n, m)."""
    sign = np.array([1.0 if d == "minimize" else -1.0 for d in directions])
    p = points * sign
    keep = []
    for i in range(len(p)):
        dominated = np.any(np.all(p <= p[i], axis=1) & np.any(p < p[i], axis=1))
        if not dominated:
            keep.append(i)
    return np.array(keep, int)


def choose(tune: Tune, cands: list[dict]) -> tuple[dict | None, list[dict], str]:
    """(the chosen candidate, the Pareto front (several objectives), the rule that chose it)."""
    ok = [c for c in cands if c["status"] == "ok"]
    if not ok:
        return None, [], "no candidate met every constraint"
    objs = tune.objectives
    if len(objs) == 1:
        sgn = 1.0 if objs[0].direction == "minimize" else -1.0
        best = min(ok, key=lambda c: (sgn * c["objective"][0], c["number"]))
        return best, [], f"the feasible candidate with the best {objs[0].label}"
    pts = np.array([c["objective"] for c in ok], float)
    front = [ok[i] for i in pareto_front(pts, [o.direction for o in objs])]
    fp = np.array([c["objective"] for c in front], float)
    if tune.choose.startswith("min:"):
        i = [o.metric for o in objs].index(tune.choose[4:])
        j = int(np.argmin(fp[:, i]))
        rule = f"the front point with the smallest {objs[i].label}"
    else:
        sign = np.array([1.0 if o.direction == "minimize" else -1.0 for o in objs])
        q = fp * sign
        lo, hi = q.min(axis=0), q.max(axis=0)
        scaled = (q - lo) / np.where(hi > lo, hi - lo, 1.0)
        j = int(np.argmin(np.linalg.norm(scaled, axis=1)))
        rule = ("the knee: the front point nearest the ideal point, each objective scaled to [0, 1] over the front "
                "(`pareto.choose = \"knee\"`)")
    return front[j], sorted(front, key=lambda c: c["objective"][0]), rule


def table(tune: Tune, per_study: list[tuple[StudySpec, list[dict]]]):
    """trials.parquet as a pyarrow table."""
    import pyarrow as pa

    gain_names, metric_names = [], []
    for st, cands in per_study:
        for g in st.space.gains:
            for n in g.names:
                if n not in gain_names:
                    gain_names.append(n)
        for c in cands:
            for m in c["metrics"]:
                if m not in metric_names:
                    metric_names.append(m)
    cols: dict[str, list] = {k: [] for k in ("controller", "number", "start", "status", "message")}
    cols.update({f"gain.{n}": [] for n in gain_names})
    cols.update({f"objective.{o.label}": [] for o in tune.objectives})
    cols.update({m: [] for m in metric_names})
    for st, cands in per_study:
        for c in cands:
            cols["controller"].append(st.label)
            for k in ("number", "start", "status", "message"):
                cols[k].append(c[k])
            for n in gain_names:
                cols[f"gain.{n}"].append(float(c["gains"].get(n, math.nan)))
            for i, o in enumerate(tune.objectives):
                cols[f"objective.{o.label}"].append(c["objective"][i] if i < len(c["objective"]) else math.nan)
            for m in metric_names:
                cols[m].append(float(c["metrics"].get(m, math.nan)))
    types = {"controller": pa.string(), "number": pa.int64(), "start": pa.bool_(), "status": pa.string(),
             "message": pa.string()}
    return pa.table({k: pa.array(v, type=types.get(k, pa.float64())) for k, v in cols.items()})


def scenario_with(st: StudySpec, controller: dict) -> dict:
    """The first case's scenario (before its draws) with ``controller`` as its [controller] table,
    keeping the scenario's model of J (J or J_scale)."""
    raw = st.cases[0].sweep.base.raw
    keep = {k: v for k, v in raw.get("controller", {}).items() if k in ("J", "J_scale")}
    rest = {k: v for k, v in raw.items() if k != "controller"}
    return {"controller": {**keep, **controller}, **rest}  # the tuned table first, where a reader looks


def _header(lines: list[str]) -> bytes:
    return ("".join(f"# {ln}\n" for ln in lines) + "\n").encode()


def validate(tune: Tune, s: int, best: dict, evaluate) -> dict:
    """The chosen gains against the starting point on the validation samples (never seen by the
    search): every run's metrics, the scores, and the per-sample objective metric of both."""
    st = tune.studies[s]
    start = st.space.start_gains()
    start_free = {n: float(start[n]) for g in st.space.gains for n in g.names}
    V = tune.validation_samples
    if V == 0:
        return {}
    runs = evaluate(s, [best["gains"], start_free], tune.samples, V)
    out = {"samples": V, "first_sample": tune.samples, "tuned": {}, "start": {}}
    for name, r in zip(("tuned", "start"), runs):
        sc = ev.score(tune, r)
        out[name] = {"status": sc["status"], "message": sc["message"], "metrics": sc["metrics"],
                     "objective": sc["values"],
                     "per_sample": {o.metric: [x[o.metric] for x in r] for o in tune.objectives},
                     "broken": broken_constraints(tune, sc)}
    out["start_gains"] = start_free
    out["tuned_gains"] = best["gains"]
    return out


def broken_constraints(tune: Tune, sc: dict) -> list[str]:
    """The spec's constraints a score breaks, each as "label: value" (the search judged the chosen
    point on its own samples; fresh samples can break what those met)."""
    return [f"{c.label}: {_num(sc['metrics'][c.label])}" for c in tune.constraints if sc["violations"][c.label] > 0]


def claims(tune: Tune, st: StudySpec, controller: dict, stream=None) -> dict:
    """Claims 2 and 4 of ``so3control reproduce`` (its CRITERIA and evaluate_claims) for a
    controller table: on the paper's scenario at its own step (1e-4 s), as reproduce runs it."""
    from so3control.apps.compare import ControllerSpec, with_controller
    from so3control.apps.reproduce import evaluate_claims
    from so3control.loop import scenario as sc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scen = with_controller(sc.load("paper"), ControllerSpec("tuned", controller["type"], controller.get("preset"),
                                                                  dict(controller.get("gains", {}))))
        res = scen.run()
    rows = evaluate_claims(res, [res, res], scen.dt)
    return {str(c.number): {"statement": c.statement, "measure": c.measure, "value": c.value, "holds": bool(c.holds)}
            for c in rows if c.number in (2, 4)}


def write_all(tune: Tune, rd, studies, evaluate, spec_arg: str, plots: bool = True, stream=None) -> dict:
    from so3control.apps.tune.report import write_report

    out = rd.out
    per_study, results, lines = [], [], []
    for s, (st, study) in enumerate(zip(tune.studies, studies)):
        cands = candidates(study, st)
        per_study.append((st, cands))
        best, front, rule = choose(tune, cands)
        entry = {"study": st, "study_obj": study, "candidates": cands, "best": best, "front": front, "rule": rule}
        if best is not None:
            entry["controller"] = st.space.controller_table(best["gains"])
            entry["validation"] = validate(tune, s, best, evaluate)
            if tune.claims:
                start_table = st.space.controller_table({})
                entry["claims"] = {"tuned": claims(tune, st, entry["controller"]),
                                   "start": claims(tune, st, start_table)}
            v = entry["validation"]
            word = f"chosen ({len(front)}-point Pareto front)" if tune.multi else "best"
            msg = (f"{st.label}: {word} " + ", ".join(f"{x.label} = {v:.4g}" for x, v in zip(tune.objectives,
                                                                                          best["objective"]))
                   + f" (candidate {best['number']})")
            if v:
                msg += (f"; validation on {v['samples']} fresh samples: {_num(v['tuned']['objective'][0])} tuned vs "
                        f"{_num(v['start']['objective'][0])} start")
                if v["tuned"]["broken"]:
                    msg += "; ON VALIDATION THE TUNED GAINS BREAK " + "; ".join(v["tuned"]["broken"])
            if "claims" in entry:
                msg += "; claims " + ", ".join(f"{k}: {'holds' if c['holds'] else 'does not hold'} ({c['value']})"
                                                for k, c in entry["claims"]["tuned"].items())
            lines.append(msg)
        else:
            lines.append(f"{st.label}: no feasible candidate in {len(cands)}")
        results.append(entry)
    atomic_write_table(out / "trials.parquet", table(tune, per_study))
    _write_best(tune, out, results)
    val = {r["study"].label: {k: r.get(k) for k in ("validation", "claims", "controller", "rule")}
           for r in results if r["best"] is not None}
    atomic_write_bytes(out / "validation.json", (json.dumps(_jsonable(val), indent=1) + "\n").encode())
    report = write_report(tune, out, results, spec_arg, plots=plots)
    return {"lines": lines, "report": str(report), "results": results}


def _write_best(tune: Tune, out, results) -> None:
    head = [f"Tuned by `so3control tune` (spec {tune.name!r}): objective "
            + ", ".join(f"{o.direction} {o.label}" for o in tune.objectives)
            + f" over {tune.samples} sample(s) of each scenario, {tune.trials} candidates, sampler {tune.sampler}."]
    done = [r for r in results if r["best"] is not None]
    for r in done:
        head.append(f"{r['study'].label}: chosen: {r['rule']}; candidate {r['best']['number']}, "
                    + ", ".join(f"{o.label} = {v:.4g}" for o, v in zip(tune.objectives, r["best"]["objective"])))
    if len(tune.studies) == 1:
        if done:
            r = done[0]
            raw = scenario_with(r["study"], r["controller"])
            raw["description"] = f"{raw.get('description', '')} Gains tuned by so3control tune ({tune.name})."
            head.append("A whole scenario: `so3control run best.toml`, a sweep's `scenario = \"best.toml\"`, "
                        "`Scenario.load`, or its [controller] table in your own scenario.")
            atomic_write_bytes(out / "best.toml", _header(head) + tomli_w.dumps(raw).encode())
    else:
        tables = []
        for r in done:
            t = {"label": r["study"].label, **r["controller"]}
            tables.append(t)
            sub = real_dir(out, r["study"].slug)  # a real folder, not a link
            atomic_write_bytes(sub / "best.toml", _header(head[:1] + [f"{r['study'].label}: {r['rule']}"])
                               + tomli_w.dumps(scenario_with(r["study"], r["controller"])).encode())
        head.append("[[controller]] tables as in a comparison suite: `so3control compare SUITE --tuned DIR` uses them "
                    "by label; DIR/LABEL/best.toml is each as a whole scenario.")
        atomic_write_bytes(out / "best.toml", _header(head) + tomli_w.dumps({"controller": tables}).encode())
    fronts = [r for r in done if r["front"]]
    if fronts:
        doc = {"point": []}
        for r in fronts:
            for c in r["front"]:
                doc["point"].append({"controller": r["study"].label, "candidate": c["number"],
                                     "chosen": c["number"] == r["best"]["number"],
                                     **{o.label: c["objective"][i] for i, o in enumerate(tune.objectives)},
                                     "gains": r["study"].space.controller_table(c["gains"])["gains"]})
        atomic_write_bytes(out / "pareto.toml", _header([f"Pareto front of {tune.name}; chosen: {fronts[0]['rule']}"])
                           + tomli_w.dumps(doc).encode())


def _num(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) and math.isfinite(v) else "undefined"
