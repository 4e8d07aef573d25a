"""``report.html`` of a results directory, built from the files the command wrote there: what
kind of directory it is comes from its manifest (``manifest.json``'s "command"), ``sweep.json``
or ``tune.json``; a sweep's ``--trial K`` folder (``trial.parquet``) is shown as a run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from so3control.apps.html import figures as F
from so3control.apps.html import folder
from so3control.apps.html.escape import file_link, json_script, plotly_text, text
from so3control.apps.html.page import Page, packed_blob
from so3control.exceptions import InputError
from so3control.loop.metrics import select as select_metrics

REPORT = "report.html"
KINDS = ("run", "reproduce", "compare", "sweep", "tune", "fly", "fly --compare")


def kind_of(directory) -> str:
    """Which command wrote ``directory`` (one of ``KINDS``), or an InputError saying what is missing."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"{d} is not a directory; give a results directory (the --out of a command)")
    manifest = folder.read_json(d, "manifest.json", required=False)
    if manifest is not None:
        command = manifest.get("command")
        if isinstance(command, str) and command in KINDS:
            return command
        raise InputError(f"{d}/manifest.json names no command of so3control ({command!r})")
    if folder.exists(d, "sweep.json"):
        return "sweep"
    if folder.exists(d, "tune.json"):
        return "tune"
    if folder.exists(d, "trial.parquet") and folder.exists(d, "metrics.json"):
        return "run"
    raise InputError(f"{d} holds no results of so3control (no manifest.json, sweep.json or tune.json); "
                     "give the --out directory of run, reproduce, compare, sweep, tune or fly")


def build(directory, out=None) -> Path:
    """Write ``report.html`` for ``directory`` (into ``out``, default the directory itself) and
    return its path. Needs plotly (and optuna for a tuning)."""
    d = Path(directory)
    kind = kind_of(d)
    page = BUILDERS[kind](d)
    path = Path(out) if out is not None else d / REPORT
    from so3control._files import atomic_write_bytes

    atomic_write_bytes(path, page.render().encode(), durable=False)
    return path


def render(directory) -> str:
    """The page of ``directory`` as a string (``build`` without writing)."""
    d = Path(directory)
    return BUILDERS[kind_of(d)](d).render()


# -- reading what the commands wrote ---------------------------------------------------------


def _numbers(table) -> np.ndarray:
    """The columns of a checked table (``folder.read_table``) as one float array (n, columns)."""
    return np.column_stack([table.column(c).to_numpy(zero_copy_only=False).astype(float) for c in table.column_names])


def read_run(d: Path, sub: str = ""):
    """A ``SimulationResult`` from a run's log (timeseries.csv or .parquet, every column of
    ``simulator.COLUMNS``) and its metrics.json, in ``d`` (or its folder ``sub``)."""
    from so3control.loop.results import SimulationResult
    from so3control.loop.simulator import COLUMNS

    at = f"{sub}/" if sub else ""
    name = next((at + n for n in ("timeseries.parquet", "timeseries.csv")
                 if folder.exists(d, at + n)), None)
    if name is None:
        raise InputError(f"{d / sub} has no timeseries.csv or timeseries.parquet to draw")
    table = folder.read_table(d, name, columns=COLUMNS)
    metrics = folder.read_json(d, at + "metrics.json", required=False) or {}
    p = d / (at + "metrics.json")
    metrics = folder.field(p, metrics, "run", (dict,), metrics)  # a sweep's --trial K: {"trial": row, "run": summary}
    info = {"own_metrics": _texts(p, folder.field(p, metrics, "own_metrics", (dict,), {}), "own_metrics"),
            "components": _texts(p, folder.field(p, metrics, "components", (dict,), {}), "components", lists=True)}
    return SimulationResult(tuple(table.column_names), _numbers(table),
                            status=folder.field(p, metrics, "status", (str,), "ok"),
                            message=folder.field(p, metrics, "message", (str,), ""),
                            loop_metrics=folder.numbers(p, metrics), info=info,
                            disturbance_onset=folder.field(p, metrics, "disturbance_onset", (float, type(None))))


def _texts(p: Path, table: dict, key: str, lists: bool = False) -> dict:
    """``table`` (metrics.json's ``key``) checked: each entry a string (or, with ``lists``, a list of
    strings), else an InputError naming the file and the entry."""
    for k, v in table.items():
        ok = isinstance(v, str) or (lists and isinstance(v, list) and all(isinstance(x, str) for x in v))
        if not ok:
            raise InputError(f'{p}: "{k}" of "{key}" must be a string{" or a list of strings" if lists else ""}, '
                             f"got {type(v).__name__}; rerun the command")
    return table


RUN_METRICS = (("status", ""),) + tuple((m.name, m.unit) for m in select_metrics((  # entries of metrics.REGISTRY
    "settling_time", "final_error_deg", "rms_error_deg", "peak_error_after_onset_deg", "recovery_time", "effort",
    "max_abs_tau")))


def run_section(page: Page, res, title: str) -> None:
    """The metrics of one run (the built-ins, then the scenario's own in-loop metrics), what ran in
    each slot, its time series (linked axes) and the animated 3-D attitude."""
    lm = res.loop_metrics
    cols, vals = [], []
    own = tuple((k, "" if u == "-" else u) for k, u in res.info.get("own_metrics", {}).items())
    for key, unit in RUN_METRICS + own:
        v = res.status if key == "status" else lm.get(key)
        if v is None:
            continue
        cols.append(f"{key} [{unit}]" if unit else key)
        vals.append(v)
    page.table(cols, [vals], sortable=False)
    if res.message:
        page.text(f"{res.message}.", note=True)
    ran = res.info.get("components", {})  # metrics.json's "components": slot → what ran (a list in some)
    if ran:
        page.table(["slot", "what ran"], [[slot, ", ".join(v) if isinstance(v, list) else v]
                                          for slot, v in ran.items() if v], sortable=False)
    fig = F.run_timeseries(res, title=f"{title}: time series")
    page.figure(fig, height=fig.layout.height,
                caption="The buttons above show the whole run, its start, or the transient after the disturbance "
                        "onset. Drag to zoom one panel, the others follow (double-click to reset); click a legend "
                        "entry to hide its curve. Vertical lines: the disturbance onset and Theorem 1's t₁, t₂, t₃ "
                        "(dashed; dash-dot with ' after the onset).")
    page.figure(F.attitude_animation(res, title=title), height=620,
                caption="The body frame (solid, R e_i) against the desired frame (dashed, R_d e_i) in the "
                        "inertial frame; ▶ play, or drag the slider.")


def page_run(d: Path, **page_options) -> Page:
    res = read_run(d)
    page = Page(f"Run: {d.name}", **page_options)
    page.heading("The run")
    run_section(page, res, d.name)
    _files_list(page, d)
    return page


def page_reproduce(d: Path, **page_options) -> Page:
    page = Page("Reproduction of the paper's simulation", **page_options)
    claims = folder.read_json(d, "claims.json", required=False) or {}
    presets = [p for p in ("paper", "levant") if folder.exists(d, p, kind="dir")]
    held = {}  # preset → {"1": true, ...}, as claims.json holds them: {"paper": {"claims": {...}}, ...}
    for p in presets:
        held[p] = folder.field(d / "claims.json", folder.field(d / "claims.json", claims, p, (dict,), {}), "claims",
                               (dict,), {}, what=f" of {p!r}")
    if claims:
        page.heading("The four claims")
        names = {"1": "e_R → 0 exponentially before the disturbance", "2": "hardly any degradation after the onset",
                 "3": "τ and dτ/dt continuous", "4": "d̄ tracks d"}
        rows = [[f"{k}. {names.get(k, '')}"] + ["holds" if held[p].get(k) else "does not hold" for p in presets]
                for k in sorted(names)]
        page.table(["claim"] + [f"`{p}` gains" for p in presets], rows, sortable=False)
        page.text("The measures and their criteria are in report.md beside this page.", note=True)
    for p in presets:
        page.heading(f"Preset `{p}`")
        run_section(page, read_run(d, p), f"preset {p}")
    _files_list(page, d)
    return page


def _best_of(rows: list[dict], cols: list[str], ok=lambda r: r.get("status") == "ok") -> dict:
    best = {}
    for c in cols:
        vals = [r[c] for r in rows if ok(r) and isinstance(r.get(c), float) and math.isfinite(r[c])]
        best[c] = min(vals) if vals else None
    return best


def metrics_table(page: Page, rows: list[dict], label: str, cols: list[str], units: dict) -> dict:
    """A sortable table, one row per controller, the best (smallest, of the runs that completed)
    of each column marked (when two or more completed: alone, a run is best at nothing); returns
    column → the best controller(s)."""
    best = _best_of(rows, cols) if sum(r["status"] == "ok" for r in rows) >= 2 else dict.fromkeys(cols)
    heads = [label, "status"] + [f"{c} [{units[c]}]" if units.get(c) else c for c in cols]
    body = [[r[label], r["status"]] + [r[c] for c in cols] for r in rows]
    page.table(heads, body, best={j + 2: best[c] for j, c in enumerate(cols)},
               bad_rows={i for i, r in enumerate(rows) if r["status"] != "ok"})
    return {c: [r[label] for r in rows if best[c] is not None and r[c] == best[c]] for c in cols}


def page_compare(d: Path, **page_options) -> Page:
    from so3control.apps.compare import METRICS

    cols = [m[0] for m in METRICS]
    rows = folder.read_csv_rows(d, "results.csv", ["scenario", "controller", "status", *cols],
                                text=("scenario", "controller", "status"))
    units = {m[0]: m[1] for m in METRICS}
    name = d.name
    md = folder.read_bytes(d, "report.md", required=False)
    if md is not None:  # the suite's own name, as the markdown report states it ("# Comparison suite `standard`")
        first = md.decode("utf-8", errors="replace").split("\n", 1)[0]
        if first.startswith("# Comparison suite `") and first.endswith("`"):
            name = first[len("# Comparison suite `"):-1]
    page = Page(f"Comparison: {name}", **page_options)
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    logs = _compare_logs(d, "runs.parquet")
    wins = {c: 0 for c in controllers}
    sections = []
    for s in scenarios:
        sr = [r for r in rows if r["scenario"] == s]
        sections.append((s, sr))
    page.heading("Who wins where")
    summary_at = len(page.parts)
    for s, sr in sections:
        page.heading(f"Scenario {s}")
        won = metrics_table(page, sr, "controller", cols, units)
        for who in won.values():
            for w in who:
                wins[w] += 1
        if s in logs:
            page.figure(F.overlay(logs[s], title=f"{s}"), height=640,
                        caption="Click a controller in the legend to hide it (double-click: show it alone); zoom "
                                "one panel, the other follows.")
    n_cells = sum(1 for s, sr in sections for c in cols if any(isinstance(r[c], float) and math.isfinite(r[c])
                                                                 for r in sr))
    order = sorted(controllers, key=lambda c: -wins[c])
    table = Page("")
    table.table(["controller", "best cells", "of"], [[c, wins[c], n_cells] for c in order], sortable=True,
                best={1: max(wins.values()) if wins else None})
    note = (f"{len(controllers)} controllers, {len(scenarios)} scenarios, {len(rows)} runs. A cell is best when it "
            "is the smallest of its column in its scenario among the runs that completed (every metric is better "
            "when smaller; ties count for each).")
    page.parts[summary_at:summary_at] = [f"<p>{text(note)}</p>", *table.parts]
    if not logs:
        page.text("This folder has no runs.parquet (written by so3control ≥ 0.1 compare), so there are no curves.",
                  note=True)
    _files_list(page, d)
    return page


def _compare_logs(d: Path, name: str) -> dict:
    """scenario → controller → (t, error angle [deg], |τ| [N·m]) from a comparison's runs.parquet."""
    table = folder.read_table(d, name, columns=("scenario", "controller", "t", "error_angle_deg", "tau_norm"),
                              numeric=("t", "error_angle_deg", "tau_norm"), required=False)
    if table is None:
        return {}
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    out: dict = {}
    scen, ctrl = cols["scenario"].astype(str), cols["controller"].astype(str)
    for s, c in dict.fromkeys(zip(scen, ctrl)):
        m = (scen == s) & (ctrl == c)
        out.setdefault(s, {})[c] = (cols["t"][m], cols["error_angle_deg"][m], cols["tau_norm"][m])
    return out


# The sweep's scatter: x and y chosen among the columns, each point's hover (the trial's drawn values,
# metrics and rerun command) and the command of a clicked point, all built here in the browser from the
# packed columns and the command's template, so the page carries each number once (a 10,000-trial
# page carried its hover as 4 MB of text and every command written out).
SCATTER_JS = """
(function () {
  var P = %(prefix)s, gd = document.getElementById(P + "sweep-scatter"), cols = window[P + "sweepColumns"];
  var parts = window[P + "sweepCommand"], drawn = %(drawn)s, shown = %(shown)s;
  var xs = document.getElementById(P + "scatter-x"), ys = document.getElementById(P + "scatter-y");
  function command(k) { return parts.join(String(cols.trial[k])); }
  function fmt(v) {  // as the tables: 4 significant digits, "—" for a missing value
    if (typeof v === "bigint") { return v.toLocaleString("en-US"); }
    if (v === null || v === undefined || isNaN(v)) { return "—"; }
    if (v === 0) { return "0"; }
    var a = Math.abs(v);
    return a >= 1e-3 && a < 1e5 ? String(Number(v.toPrecision(4))) : v.toExponential(2);
  }
  // a name or a value as Plotly shows it literally (escape.plotly_text's rule, in the browser)
  function esc(t) {
    return String(t).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
  }
  function hover(k) {
    var lines = ["<b>trial " + cols.trial[k] + "</b>: " + esc(cols.status[k]) + ", "
                 + (cols.success[k] ? "success" : "failure")];
    drawn.concat(shown).forEach(function (c) { lines.push(esc(c) + " = " + fmt(cols[c][k])); });
    lines.push(esc(command(k)));
    return lines.join("<br>");
  }
  // each trace's points are the rows in its customdata (decoded in _fullData: gd.data keeps the page's base64)
  function rows() { return gd._fullData.map(function (tr) { return Array.from(tr.customdata); }); }
  function pick(name) {
    return rows().map(function (ks) { return ks.map(function (k) { return cols[name][k]; }); });
  }
  function update() {
    Plotly.restyle(gd, {x: pick(xs.value), y: pick(ys.value)});
    Plotly.relayout(gd, {"xaxis.title.text": esc(xs.value), "yaxis.title.text": esc(ys.value)});
  }
  if (!gd.drawn) { return; }  // no plotly.js: the figure's div says so
  gd.drawn.then(function () {
    Plotly.restyle(gd, {text: rows().map(function (ks) { return ks.map(hover); })});
    xs.addEventListener("change", update); ys.addEventListener("change", update);
    gd.on("plotly_click", function (ev) {
      document.getElementById(P + "scatter-picked").textContent = command(ev.points[0].customdata);
    });
  });
})();
"""

COMMAND_SLOT = 987654321987  # a trial number no sweep has: where the template's trial number goes


def command_template(spec_arg: str, d: Path) -> list[str]:
    """``rerun_command`` split where the trial number goes: joined with k, the command of trial k."""
    from so3control.apps.sweep.report import rerun_command

    return rerun_command(spec_arg, COMMAND_SLOT, d).split(str(COMMAND_SLOT))


def page_sweep(d: Path, **page_options) -> Page:
    from so3control.apps.sweep.report import angle_bins, rerun_command, wilson_interval, worst_trials

    manifest = folder.read_json(d, "sweep.json")
    name = folder.field(d / "sweep.json", manifest, "name", (str,), d.name)
    spec_arg = folder.field(d / "sweep.json", manifest, "spec_arg", (str, type(None))) or name
    measured = ("trial", "seed", "success", "initial_error_deg", "final_error_deg", "settling_time")
    table = folder.read_table(d, "trials.parquet", columns=("status", *measured), numeric=measured, text=("status",))
    page = Page(f"Sweep {name}", **page_options)
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    n = table.num_rows
    success = cols["success"].astype(bool)
    k = int(success.sum())
    lo, hi = wilson_interval(k, n)
    page.heading("Success")
    page.raw(f"<p><b>{k:,} of {n:,} trials succeed: {100 * k / n:.2f} %</b> (95 % Wilson interval "
             f"{100 * lo:.2f} – {100 * hi:.2f} %).</p>")
    angle = cols["initial_error_deg"].astype(float)
    bins = angle_bins(angle)
    import plotly.graph_objects as go

    xs, rate, err_lo, err_hi, counts = [], [], [], [], []
    for b_lo, b_hi, m in bins:
        kk, nn = int(success[m].sum()), int(m.sum())
        a, b = wilson_interval(kk, nn)
        xs.append(0.5 * (b_lo + b_hi))
        rate.append(100 * kk / nn)
        err_lo.append(100 * (kk / nn - a))
        err_hi.append(100 * (b - kk / nn))
        counts.append(f"{b_lo:g}–{b_hi:g}°: {kk} of {nn}" if b_lo != b_hi else f"{b_lo:g}°: {kk} of {nn}")
    fig = go.Figure(go.Scatter(x=xs, y=rate, mode="markers+lines", name="success rate",
                               error_y=dict(type="data", symmetric=False, array=err_hi, arrayminus=err_lo),
                               text=counts, hovertemplate="%{text}: %{y:.1f} %<extra></extra>"))
    fig.update_layout(title=dict(text="success rate against the initial error angle (95 % Wilson intervals)", x=0.01),
                      xaxis_title="initial error angle [deg]", yaxis_title="success rate [%]",
                      yaxis_range=[0, 105], template="plotly_white", height=420)
    page.figure(fig, height=420)

    page.heading("Explore the trials")
    numeric = [c for c in table.column_names if cols[c].dtype.kind in "fiub" and c != "seed"
               and np.isfinite(cols[c].astype(float)).any()]  # a column of NaN only draws nothing
    x0 = "initial_error_deg" if "initial_error_deg" in numeric else numeric[0]
    y0 = "settling_time" if "settling_time" in numeric else numeric[1]
    trial = cols["trial"].astype(int)
    # what was drawn for a trial: the columns between "success" and "initial_error_deg" (the spec's
    # grid point and parameters, ``Sweep.schema``), the seed and the initial angle
    names = table.column_names
    drawn = ["seed"] + names[names.index("success") + 1: names.index("initial_error_deg") + 1]
    shown = [c for c in ("final_error_deg", "settling_time") if c in cols]
    gl = go.Scattergl if n > 3000 else go.Scatter
    fig = go.Figure()
    worst = worst_trials(table)
    small = 6 if n < 2000 else 4
    for name, idx, marker in (
            ("success", np.flatnonzero(success), dict(color="#1f77b4", size=small, opacity=0.7)),
            ("failure", np.flatnonzero(~success), dict(color="#d62728", size=small, opacity=0.7)),
            # ringed, so the trials of the table below stand out among thousands
            (f"the {len(worst)} worst (table below)", np.asarray(worst),
             dict(color="rgba(0,0,0,0)", size=small + 7, line=dict(color="#111", width=1.6)))):
        if not len(idx):
            continue
        fig.add_trace(gl(x=cols[x0].astype(np.float32)[idx], y=cols[y0].astype(np.float32)[idx], mode="markers",
                         name=name, customdata=idx.astype(np.int32), hovertemplate="%{text}<extra></extra>",
                         marker=marker))
    fig.update_layout(xaxis_title=plotly_text(x0), yaxis_title=plotly_text(y0), template="plotly_white", height=520,
                      title=dict(text="any two columns of trials.parquet: hover a trial for its parameters and the "
                                      "command that reruns it; click it to copy the command below", x=0.01))
    pre = page.prefix
    def options(chosen):
        return "".join(f'<option value="{text(c)}"{" selected" if c == chosen else ""}>{text(c)}</option>'
                       for c in numeric)

    page.raw(f'<p>x: <select id="{text(pre)}scatter-x">{options(x0)}</select> '
             f'y: <select id="{text(pre)}scatter-y">{options(y0)}</select></p>')
    page.figure(fig, height=520, div_id="sweep-scatter")
    page.raw(f'<pre class="cmd" id="{text(pre)}scatter-picked">(click a trial)</pre>')
    packed = {c: cols[c] for c in dict.fromkeys(["trial", "status", "success", *drawn, *shown, *numeric])}
    page.raw(packed_blob(pre + "sweepColumns", packed))
    page.raw(f"<script>window[{json_script(pre + 'sweepCommand')}] = {json_script(command_template(spec_arg, d))};"
             "</script>")
    page.script(SCATTER_JS % {"prefix": json_script(pre), "drawn": json_script(drawn), "shown": json_script(shown)})

    page.heading("Worst trials")
    page.text("Failures first (by final error), then the successes slowest to settle. Rerun one alone, with its full "
              "time series and figures, by its command.")
    wcols = ["trial", "status", "success", "initial_error_deg", "final_error_deg", "settling_time"]
    wcols += [c for c in ("peak_error_after_onset_deg", "max_error_deg") if c in cols][:1]
    rows = [[_item(cols[c][i]) for c in wcols] + [rerun_command(spec_arg, int(trial[i]), d)] for i in worst]
    page.table(wcols + ["rerun"], rows, bad_rows={j for j, i in enumerate(worst) if not success[i]})
    _files_list(page, d)
    return page


def _item(v):
    return v.item() if hasattr(v, "item") else v


def page_tune(d: Path, **page_options) -> Page:
    import optuna

    from so3control.apps.tune.outputs import candidates, choose
    from so3control.apps.tune.spec import from_normalized

    manifest = folder.read_json(d, "tune.json")
    spec = folder.field(d / "tune.json", manifest, "spec", (dict,))
    if spec is None:
        raise InputError(f"{d / 'tune.json'} holds no \"spec\"; the page draws a study by its spec (rerun the command)")
    try:
        tune = from_normalized(spec)
    except (KeyError, TypeError, AttributeError, IndexError) as e:  # from_dict checks the spec; this, its shape
        raise InputError(f"{d / 'tune.json'}: its \"spec\" is not one tune wrote ({type(e).__name__}: {e}); "
                         "rerun the command") from None
    validation = folder.read_json(d, "validation.json", required=False) or {}
    storage = _study_storage(d)
    # titled by the spec's own name, as tune.json records it (the spec inside leaves its free text out)
    page = Page(f"Tuning {folder.field(d / 'tune.json', manifest, 'name', (str,), None) or d.name}", **page_options)
    page.text("Objective(s): " + "; ".join(f"{o.direction} {o.label}" for o in tune.objectives)
              + f"; sampler {tune.sampler}.")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    import sqlalchemy.exc

    try:  # every study's candidates read at once, so a study.db that is not one is answered before any figure
        names = optuna.get_all_study_names(storage)
        cands_of = {st.label: candidates(optuna.load_study(study_name=st.label, storage=storage), st)
                    for st in tune.studies if st.label in names}
    except (sqlalchemy.exc.SQLAlchemyError, optuna.exceptions.OptunaError, KeyError, TypeError, ValueError) as e:
        raise InputError(f"{d / 'study.db'} is not the Optuna study tune wrote ({type(e).__name__}: "
                         f"{' '.join(str(e).split())[:120]}); rerun the command") from None
    for st in tune.studies:
        if st.label not in cands_of:
            continue
        cands = cands_of[st.label]
        best, front, rule = choose(tune, cands)
        page.heading(st.label)
        ok = [c for c in cands if c["status"] == "ok"]
        page.text(f"{len(cands)} candidates, {len(ok)} feasible; chosen: {rule}"
                  + (f" (candidate {best['number']})" if best else "") + ".")
        feasible = _feasible_study(tune, st, ok)
        if feasible is None:
            page.text("No feasible candidate: nothing to draw.", note=True)
            continue
        names_o = [plotly_text(o.label) for o in tune.objectives]  # Optuna writes them into its figures' texts
        label = plotly_text(st.label)
        if tune.multi:
            fig = optuna.visualization.plot_optimization_history(feasible, target=lambda t: t.values[0],
                                                                  target_name=names_o[0])
        else:
            fig = optuna.visualization.plot_optimization_history(feasible, target_name=names_o[0])
        _drop_empty(fig).update_layout(title=f"{label}: history of the feasible candidates (Optuna)",
                                       template="plotly_white")
        page.figure(fig, height=440)
        if len(st.space.gains) >= 2 and len(ok) >= 4:
            try:
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # "low target values" is what a minimized objective wants
                    fig = optuna.visualization.plot_param_importances(
                        feasible, evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                        target=(lambda t: t.values[0]) if tune.multi else None, target_name=names_o[0])
                fig.update_layout(title=f"{label}: which gains matter for {names_o[0]} (PED-ANOVA, Optuna)",
                                  template="plotly_white")
                page.figure(fig, height=380)
            except Exception as e:  # noqa: BLE001 - importance is a diagnostic; say why it is missing
                page.text(f"Importance not available: {e}", note=True)
        if tune.multi and best is not None:
            fig = optuna.visualization.plot_pareto_front(feasible, target_names=names_o[:2],
                                                         targets=lambda t: t.values[:2])
            import plotly.graph_objects as go

            _drop_empty(fig).add_trace(go.Scatter(x=[best["objective"][0]], y=[best["objective"][1]], mode="markers",
                                     name=f"chosen (candidate {best['number']})",
                                     marker=dict(symbol="star", size=18, color="#d62728",
                                                 line=dict(color="black", width=1))))
            fig.update_layout(title=f"{label}: Pareto front (Optuna) and the chosen point", template="plotly_white",
                              legend=dict(orientation="h", y=-0.18))  # below: the colour bars hold the right
            page.figure(fig, height=460)
        v = _validation(d / "validation.json", validation, st.label, tune)
        if v:
            import plotly.graph_objects as go

            o = tune.objectives[0]
            fig = go.Figure()
            ys = [np.asarray([np.nan if x is None else x for x in v[name]["per_sample"][o.metric]], float)
                  for name in ("start", "tuned")]
            for name, y in zip(("start", "tuned"), ys):
                fig.add_trace(go.Box(y=y, name=name, boxpoints="all", jitter=0.3))
            log = spans_decades(np.concatenate(ys))
            fig.update_layout(title=f"{label}: validation on {v['samples']} fresh sample(s) per scenario, "
                                    f"{plotly_text(o.metric)}" + (" (log)" if log else ""),
                              yaxis_title=plotly_text(o.metric), template="plotly_white")
            if log:
                fig.update_yaxes(type="log", exponentformat="power")
            page.figure(fig, height=420)
            rows = [[ob.label, _num(v["start"]["objective"][i]), _num(v["tuned"]["objective"][i])]
                    for i, ob in enumerate(tune.objectives)]
            page.table(["objective on the validation samples", "start", "tuned"], rows, sortable=False)
        if best is not None:
            start = st.space.start_gains()
            rows = [[n, float(start[n]), float(best["gains"][n])] for g in st.space.gains for n in g.names]
            page.table(["gain", "start", "tuned"], rows, sortable=False)
    _files_list(page, d)
    return page


def spans_decades(values, decades: float = 2.0) -> bool:
    """Whether the finite ``values``, all positive, span more than ``decades`` decades (max/min >
    10^decades): then a log axis shows them all, where a linear one flattens the small ones onto 0."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return bool(len(v) >= 2 and v.min() > 0 and v.max() > 10.0 ** decades * v.min())


def _num(v):
    return math.nan if v is None else v


def _study_storage(d: Path):
    """The storage of ``d/study.db``, opened read-only (a report writes nothing into the study)."""
    from urllib.parse import quote

    import optuna
    import sqlalchemy.exc

    p = folder.checked(d, "study.db", folder.MAX_TABLE_BYTES)

    url = f"sqlite:///file:{quote(str(p.resolve()))}?mode=ro&uri=true"
    try:
        return optuna.storages.RDBStorage(url, skip_table_creation=True)
    except (sqlalchemy.exc.SQLAlchemyError, optuna.exceptions.OptunaError) as e:
        raise InputError(f"{d / 'study.db'} is not the Optuna study tune wrote ({type(e).__name__}); "
                         "rerun the command") from None


def _validation(p: Path, validation: dict, label: str, tune) -> dict:
    """``validation.json``'s entry of the study ``label`` (``{}`` when there is none), each value the
    page draws checked: numbers (or null) per sample and per objective, for start and tuned."""
    v = validation.get(label)
    if v is None:
        return {}
    try:
        v = v.get("validation") or {}
        if not v:
            return {}
        o = tune.objectives[0]
        out = {"samples": int(v["samples"])}
        for name in ("start", "tuned"):
            per = [None if x is None else float(x) for x in v[name]["per_sample"][o.metric]]
            objective = [None if x is None else float(x) for x in v[name]["objective"][:len(tune.objectives)]]
            if len(objective) < len(tune.objectives):
                raise IndexError("fewer objectives than the spec has")
            out[name] = {"per_sample": {o.metric: per}, "objective": objective}
        return out
    except (AttributeError, KeyError, TypeError, ValueError, IndexError, OverflowError) as e:
        raise InputError(f"{p}: the validation of {label!r} is not what tune wrote ({type(e).__name__}: {e}); "
                         "rerun the command") from None


def _drop_empty(fig):
    """Optuna's figures keep a trace for a category with no trial (e.g. infeasible): drop those, a
    reader sees an entry in the legend that draws nothing."""
    fig.data = [t for t in fig.data if t.x is None or len(t.x) > 0]
    return fig


def _feasible_study(tune, st, ok):
    """An in-memory Optuna study of the feasible candidates only, with their true objective values
    (the stored study holds a penalty for the others, which would flatten every figure)."""
    import optuna

    if not ok:
        return None
    dirs = [o.direction for o in tune.objectives]
    study = optuna.create_study(directions=dirs) if len(dirs) > 1 else optuna.create_study(direction=dirs[0])
    dists = st.space.distributions()
    start = st.space.start_gains()
    feasible = {c["number"]: c for c in ok}
    drawn = False
    # every number up to the last feasible one, the others as failed trials (drawn by no figure), so
    # that a figure's "Trial N" is candidate N, as the page's text and tune's tables number them
    for n in range(max(feasible) + 1):
        c = feasible.get(n)
        values = [float(x) for x in c["objective"]] if c is not None else []
        if c is None or not all(math.isfinite(x) for x in values):
            study.add_trial(optuna.trial.create_trial(state=optuna.trial.TrialState.FAIL))
            continue
        params = {g.key: g.encode({**start, **c["gains"]}) for g in st.space.gains}
        study.add_trial(optuna.trial.create_trial(params=params, distributions=dists,
                                                  values=values if len(dirs) > 1 else None,
                                                  value=values[0] if len(dirs) == 1 else None))
        drawn = True
    return study if drawn else None


FLIGHT_COLUMNS = ("t", *(f"{v}_{a}" for v in ("x", "x_ref") for a in "xyz"), "position_error_m",
                  "attitude_error_deg")  # what the page draws (and rotor_speed_K, dhat_x where there)


def _read_flight(d: Path, name: str, label: str, metrics: dict):
    from so3control.apps.flight import FlightResult

    table = folder.read_table(d, name, columns=FLIGHT_COLUMNS)
    data = _numbers(table)
    has_dhat = "dhat_x" in table.column_names and bool(np.isfinite(table.column("dhat_x").to_numpy()).any())
    return FlightResult(metrics.get("flight", ""), metrics.get("vehicle", ""), label, tuple(table.column_names),
                        data, metrics, metrics.get("status", "ok"), has_dhat)


def page_fly(d: Path, **page_options) -> Page:
    kind = kind_of(d)
    flights, rows = {}, []
    if kind == "fly":
        raw = folder.read_json(d, "metrics.json")
        p = d / "metrics.json"
        m = {k: folder.field(p, raw, k, (str,), "") for k in ("flight", "vehicle", "controller", "status",
                                                               "message")}
        if not m["controller"]:
            raise InputError(f'{p} names no "controller"; it is not what fly wrote (rerun the command)')
        m = {**folder.numbers(p, raw), **m, "status": m["status"] or "ok"}
        flights[m["controller"]] = _read_flight(d, "timeseries.parquet", m["controller"], m)
        rows = [{"controller": m["controller"], **m}]
        title = f"Flight {m['flight']} on the {m['vehicle']}"
    else:
        rows = folder.read_csv_rows(d, "results.csv", ["controller", "flight", "vehicle", "status"],
                                    text=("controller", "flight", "vehicle", "status", "message"))
        for r in rows:
            name = f"logs/{_safe(r['controller'])}.parquet"
            if folder.exists(d, name):
                flights[r["controller"]] = _read_flight(d, name, r["controller"], r)
        title = f"Flight {rows[0]['flight']} on the {rows[0]['vehicle']}" if rows else d.name
    page = Page(title, **page_options)
    fly_sections(page, flights, rows)
    _files_list(page, d)
    return page


def fly_sections(page: Page, flights: dict, rows: list[dict]) -> None:
    """A flight's (or several flights') metrics table, 3-D path, errors and rotor speeds."""
    from so3control.apps.flight import METRICS

    cols = [m[0] for m in METRICS if m[0] in rows[0]]
    units = {m[0]: m[1] for m in METRICS}
    page.heading("Metrics")
    metrics_table(page, rows, "controller", cols, units)
    if flights:
        first = next(iter(flights.values()))
        page.heading("Path")
        page.figure(F.flight_path({k: r.vec("x") for k, r in flights.items()}, first.vec("x_ref"),
                                  title="3-D path against the reference (equal axes)"), height=600)
        page.heading("Errors")
        page.figure(F.flight_errors(flights, title="position and attitude error"), height=620)
        page.heading("Rotor speeds")
        page.figure(F.rotor_speeds(flights, title="rotor speeds"), height=420)
    else:
        page.text("No flight logs in this folder (logs/LABEL.parquet): only the table.", note=True)


def _safe(label: str) -> str:
    from so3control._files import safe_name

    return safe_name(label)


def _files_list(page: Page, d: Path) -> None:
    """Every file of the folder and of its folders (a reproduction's paper/ and levant/), linked;
    links left out: a report shows only the folder's own files."""
    names = [n for n in folder.listing(d) if n != REPORT]
    page.heading("Files")
    if page.notebook:  # links would resolve beside the notebook, not beside the files
        page.raw(f"<p>In <code>{text(d.resolve())}</code>: " + ", ".join(text(n) for n in names) + "</p>")
        return
    page.raw("<p>" + ", ".join(file_link(n) for n in names) + "</p>")


BUILDERS = {"run": page_run, "reproduce": page_reproduce, "compare": page_compare, "sweep": page_sweep,
            "tune": page_tune, "fly": page_fly, "fly --compare": page_fly}
