"""Comparison suites: every listed controller on every listed scenario, measured the same way.

A suite file (TOML):

    name = "standard"
    description = "..."
    [[controller]]                  # one table per controller
    label = "paper (levant)"        # its name in tables and plots (default: type/preset)
    type = "continuous_smc"
    preset = "levant"
    gains = { k_aw = 50.0 }         # optional overrides of the defaults
    only = ["saturation_mismatch"]  # optional: run on these scenarios only
    implementation = "c"            # optional: the law exported to C, in the loop (sampled scenarios)
    precision = "float"             # optional, with implementation = "c": its real type
    [[scenario]]                    # one table per scenario
    name = "paper"                  # a built-in scenario or a .toml path (relative to the suite)
    label = "paper"                 # optional
    overrides = { "simulation.duration" = 12.0 }   # optional dotted overrides

Each scenario keeps its own plant, reference, disturbance, sensors, actuators, integrator and
control mode, and its controller section's J or J_scale (model mismatch) and implementation and
precision (the law exported to C, unless the suite's controller says otherwise); only the
controller's type, preset and gains change. ``run_suite`` writes ``results.csv`` (one row per controller ×
scenario), ``report.md`` (a table per scenario, the best value of each column in bold) and overlay
plots per scenario.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from so3control import _files
from so3control._jit import loop_compiles
from so3control._text import fmt as _fmt
from so3control._text import md_cell
from so3control.apps.progress import Progress
from so3control.components.controllers import controller_class
from so3control.components.disturbances import Term
from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.loop import simulator
from so3control.loop.metrics import select as select_metrics
from so3control.validate import check_keys, string, table, tables

SUITE_KEYS = {"name", "description", "controller", "scenario"}
CONTROLLER_KEYS = {"label", "type", "preset", "gains", "only", "implementation", "precision"}
SCENARIO_KEYS = {"name", "label", "overrides"}

# the comparison's columns, entries of ``metrics.REGISTRY``; every one is better when smaller
COLUMNS = ("settling_time", "final_error_deg", "rms_error_deg", "peak_error_after_onset_deg", "recovery_time",
           "effort", "chattering_index", "max_dtau_dt", "dhat_error_rms")
METRICS = tuple((m.name, m.unit, m.meaning) for m in select_metrics(COLUMNS))  # (column, unit, meaning)


@dataclass
class ControllerSpec:
    label: str
    type: str
    preset: str | None = None
    gains: dict = field(default_factory=dict)
    only: tuple[str, ...] | None = None
    implementation: str | None = None  # "python" | "c" (``scenario``'s controller.implementation)
    precision: str | None = None


@dataclass
class ScenarioSpec:
    label: str
    scenario: sc.Scenario


@dataclass
class Suite:
    name: str
    description: str
    controllers: list[ControllerSpec]
    scenarios: list[ScenarioSpec]

    def runs(self):
        for s in self.scenarios:
            for c in self.controllers:
                if c.only is None or s.label in c.only:
                    yield c, s


def suite_from_dict(raw: dict, base_dir: Path, source: str) -> Suite:
    check_keys("", raw, SUITE_KEYS)
    ctrls = tables("controller", raw.get("controller", []), '[[controller]] type = "continuous_smc"')
    scens = tables("scenario", raw.get("scenario", []), '[[scenario]] name = "paper"')
    if not ctrls or not scens:
        raise InputError(f"{source}: a suite needs at least one [[controller]] and one [[scenario]]")
    name = string("name", raw.get("name", Path(source).stem))
    description = string("description", raw.get("description", ""))
    specs = []
    for i, c in enumerate(ctrls):
        check_keys(f"controller[{i}].", c, CONTROLLER_KEYS)
        if "type" not in c:
            raise InputError(f"`controller[{i}]` needs `type`: a registry name (e.g. \"continuous_smc\"), "
                             "'module:Class' or 'file.py:Class'")
        kind = string(f"controller[{i}].type", c["type"])
        try:
            controller_class(kind)  # a registry name, 'module:Class' or 'file.py:Class'
        except InputError as e:
            raise InputError(f"`controller[{i}].type`: {e}") from None
        preset = string(f"controller[{i}].preset", c.get("preset"), optional=True)
        gains = table(f"controller[{i}].gains", c.get("gains", {}), "gains = { k_aw = 50.0 }")
        label = string(f"controller[{i}].label", c.get("label"), optional=True) or "/".join(
            x for x in (kind, preset) if x)
        only = c.get("only")
        if only is not None and (not isinstance(only, list) or not all(isinstance(o, str) for o in only)):
            raise InputError(f"`controller[{i}].only` must be a list of scenario labels, e.g. only = [\"paper\"], "
                             f"got {only!r}")
        if only is not None and not only:
            raise InputError(f"`controller[{i}].only` is empty: the controller would run on no scenario; "
                             "list scenario labels, or drop `only` to run it on every one")
        implementation = string(f"controller[{i}].implementation", c.get("implementation"), optional=True)
        precision = string(f"controller[{i}].precision", c.get("precision"), optional=True)
        specs.append(ControllerSpec(label, kind, preset, dict(gains), tuple(only) if only is not None else None,
                                    implementation, precision))
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise InputError(f"controller labels must be unique, got {labels}; set `label` on each")
    scenarios = []
    for i, s in enumerate(scens):
        check_keys(f"scenario[{i}].", s, SCENARIO_KEYS)
        if "name" not in s:
            raise InputError(f"`scenario[{i}]` needs `name`: a built-in scenario or a .toml path")
        string(f"scenario[{i}].name", s["name"])
        label = string(f"scenario[{i}].label", s.get("label"), optional=True)
        overrides = table(f"scenario[{i}].overrides", s.get("overrides", {}),
                          'overrides = { "simulation.duration" = 12.0 }')
        path = Path(s["name"])
        target = str(base_dir / path) if path.suffix == ".toml" and not path.is_absolute() else s["name"]
        try:
            scen = sc.load(target)
            if overrides:
                scen = scen.with_overrides(dict(overrides))
        except InputError as e:
            raise InputError(f"scenario[{i}] ({s['name']}): {e}") from None
        scenarios.append(ScenarioSpec(scen.name if label is None else label, scen))
    names = {s.label for s in scenarios}
    if len(names) != len(scenarios):
        raise InputError(f"scenario labels repeat: {[s.label for s in scenarios]}; set a distinct `label` on each")
    _files.distinct_names([s.label for s in scenarios], "scenario")  # the figures are named by the label
    for c in specs:
        for o in c.only or ():
            if o not in names:
                raise InputError(f"controller {c.label!r}: `only` names {o!r}, which is not a scenario of the suite "
                                 f"({', '.join(sorted(names))})")
    suite = Suite(name, description, specs, scenarios)
    for c, s in suite.runs():  # validate every controller × scenario before running anything
        with_controller(s.scenario, c)
    return suite


def builtin_suites() -> list[str]:
    return _files.builtin_names("so3control.suites")


def load_suite(path_or_name) -> Suite:
    """A suite from a TOML file, or a built-in suite by name."""
    text, source, folder = _files.read(path_or_name, "so3control.suites", "suite")
    raw = _files.parse_toml(text, source, folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scenario warnings are shown when the scenario runs
        return suite_from_dict(raw, folder or Path("."), source)


def with_controller(scen: sc.Scenario, c: ControllerSpec) -> sc.Scenario:
    raw = dict(scen.raw)
    # the scenario's model (J, J_scale) and how its law runs (implementation, precision) stay
    ctrl = {k: v for k, v in raw.get("controller", {}).items() if k in ("J", "J_scale", "implementation", "precision")}
    if getattr(c, "implementation", None) is not None:
        ctrl.pop("precision", None)  # the spec says how its law runs
    ctrl["type"] = c.type
    if c.preset:
        ctrl["preset"] = c.preset
    if c.gains:
        ctrl["gains"] = dict(c.gains)
    for key in ("implementation", "precision"):
        if getattr(c, key, None) is not None:
            ctrl[key] = getattr(c, key)
    raw["controller"] = ctrl
    return sc.from_dict(raw, source=f"{scen.name} × {c.label}")


def measure(res, scen: sc.Scenario) -> dict:
    """The comparison's metrics of one run (``COLUMNS``): the loop's own and those of its log."""
    from so3control.loop import metrics as M

    lm = res.loop_metrics
    log = M.log_metrics(res)
    row = {"status": res.status, "message": res.message}
    row.update({c: float(lm[c] if c in lm else log.get(c, math.nan)) for c in COLUMNS})
    if scen.disturbance_onset is None:
        row["peak_error_after_onset_deg"] = math.nan
    row.update({m: float(lm.get(m, math.nan)) for m in scen.metric_names})  # the scenario's own ([[metric]])
    return row


PLOT_ROWS = 4000  # rows of a run's log kept for the overlay figures (the metrics use the whole log)


def _kernel_group(scen: sc.Scenario) -> tuple:
    """What decides the compiled loop a run needs (``_kernel``): runs with the same key share it."""
    act, ref = type(scen.actuator), type(scen.reference)
    laws = tuple(type(d).law for d in scen.disturbance if not isinstance(d, Term))
    return (type(scen.controller), act.applied_law, act.rates_law, getattr(ref, "law", None), laws)


def _run_pieces(suite: Suite, order: list[int], start: int, stop: int) -> list[tuple]:
    """Runs ``order[start:stop]`` of ``suite.runs()``: (index, metrics row, the result with its log
    thinned to ``PLOT_ROWS`` for the figures). A module-level function: the pool's workers call it."""
    runs = list(suite.runs())
    out = []
    for k in order[start:stop]:
        c, s = runs[k]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scen = with_controller(s.scenario, c)
        compiled, t0 = loop_compiles(), time.perf_counter()
        res = scen.run()
        seconds = None if loop_compiles() > compiled else time.perf_counter() - t0  # a compile is no run's time
        row = {"controller": c.label, "scenario": s.label, **measure(res, scen)}
        every = max(1, math.ceil(len(res.data) / PLOT_ROWS))
        thin = dataclasses.replace(res, data=res.data[::every].copy())
        out.append((k, row, thin, res.info["steps"], seconds))
    return out


def _prime_piece(suite: Suite, order: list[int], share: int, shares: int) -> list:
    """Share ``share`` of ``shares`` of the compiled functions every loop shares, for the types of the
    suite's first run (``simulator.SHARED``); nothing to report. A module-level function for the pool."""
    c, s = list(suite.runs())[order[0]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with_controller(s.scenario, c).run(prime=(share, shares))
    return []


class Comparison(list):
    """What ``run_suite`` returns: the rows of results.csv (a list of dicts, one per run) and ``out``,
    the results directory; in a notebook it shows the figures of the directory's report page."""

    def __init__(self, rows, out):
        super().__init__(rows)
        self.out = Path(out)

    def _repr_html_(self) -> str:
        from so3control.apps.html import directory_html

        return directory_html(self.out)


def run_suite(suite: Suite, out_dir, progress=True, tuned=None, workers: int | None = None) -> Comparison:
    """Run every controller × scenario; write results.csv, report.md and plots into out_dir; return
    the rows (``Comparison``).

    workers: processes (default: every core). The runs are grouped by the compiled loop they need
    and each group goes to one worker, so on an empty compile cache the groups compile side by side
    and no loop is compiled twice (measured: faster than compiling the first group here before the
    fork, 40 s against 44 s cold for the standard suite). On an empty cache the workers first split
    what every loop shares (``simulate(prime=...)``), instead of each compiling all of it with its
    first group (measured on 2 cores: 33 s cold against 36 s). tuned: (tuning directory, labels of the
    controllers whose gains come from it), for the report."""
    from so3control.apps import executors
    from so3control.apps.plotting import overlay

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"--workers must be a whole number ≥ 1, got {workers!r}")
    output = _files.Output(out_dir, "compare")
    runs = list(suite.runs())
    groups: dict[tuple, list[int]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k, (c, s) in enumerate(runs):
            groups.setdefault(_kernel_group(with_controller(s.scenario, c)), []).append(k)
    ordered = sorted(groups.values(), key=len, reverse=True)
    order = [k for g in ordered for k in g]
    pieces, a = [], 0
    for g in ordered:
        pieces.append((a, a + len(g)))
        a += len(g)
    n = min(workers or executors.cpu_count(), len(pieces))
    bar = Progress(len(runs), unit="runs", workers=n) if progress else None
    found: dict[int, tuple] = {}

    def done(items):
        for k, row, res, steps, seconds in items:
            found[k] = (row, res)
            if bar:
                bar.advance(1, steps, seconds)

    t0 = time.perf_counter()
    if n <= 1:
        executors.run_serial(_run_pieces, (suite, order), pieces, done)
    else:
        # an empty cache: the workers first split what every loop shares
        prime = None if simulator.shared_compiled() else (_prime_piece, (suite, order), [(i, n) for i in range(n)])
        executors.run_pool(_run_pieces, (suite, order), pieces, n, done, sys.stderr, before=prime)
    if bar:
        bar.close()
    rows, by_scenario = [], {}
    for k, (c, s) in enumerate(runs):
        row, res = found[k]
        rows.append(row)
        by_scenario.setdefault(s.label, {})[c.label] = res
    elapsed = time.perf_counter() - t0
    _write_csv(output.path("results.csv"), rows)
    files = _files.distinct_names(by_scenario, "scenario")
    for label, results in by_scenario.items():
        overlay(results, output.path(f"{files[label]}_error.png"), title=f"{label}: attitude error angle")
        overlay(results, output.path(f"{files[label]}_torque.png"), quantity="tau", ylabel="|τ| [N·m]", log=False,
                title=f"{label}: commanded torque")
    output.write_text("report.md", _report(suite, rows, elapsed, tuned))
    _write_logs(output.path("runs.parquet"), by_scenario)
    from so3control.apps import html

    output.add([html.build(output.out)])
    output.done()
    return Comparison(rows, output.out)


def _write_logs(path: Path, by_scenario: dict) -> None:
    """The curves of the figures, for ``report.html``: one row per logged step of each run (thinned
    to ``PLOT_ROWS``): scenario, controller, t [s], error_angle_deg, tau_norm [N·m]."""
    import numpy as np
    import pyarrow as pa

    parts = {k: [] for k in ("scenario", "controller", "t", "error_angle_deg", "tau_norm")}
    for s, results in by_scenario.items():
        for c, r in results.items():
            parts["scenario"].append(np.full(len(r.t), s, dtype=object))
            parts["controller"].append(np.full(len(r.t), c, dtype=object))
            parts["t"].append(r.t)
            parts["error_angle_deg"].append(r.error_angle_deg)
            parts["tau_norm"].append(np.linalg.norm(r.tau, axis=1))
    _files.atomic_write_table(path, pa.table({k: np.concatenate(v) for k, v in parts.items()}))


def _write_csv(path: Path, rows: list[dict]) -> None:
    cols = ["controller", "scenario", "status"] + [m[0] for m in METRICS]
    cols += list(dict.fromkeys(k for r in rows for k in r if k not in cols and k not in ("message",)
                               and isinstance(r[k], float)))  # the scenarios' own metrics ([[metric]])
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(cols)
    for r in rows:
        v = [r.get(c, math.nan) for c in cols]
        w.writerow([x if not isinstance(x, float) else (repr(x) if math.isfinite(x) else "nan") for x in v])
    _files.atomic_write_bytes(path, text.getvalue().encode())


def _own_controller(scen: sc.Scenario) -> str:
    """The controller a scenario file sets itself (type, preset, gains), as the report names it; ""
    when it sets none (the suite's controller replaces it either way)."""
    own = scen.raw.get("controller", {})
    if not any(k in own for k in ("type", "preset", "gains")):
        return ""
    words = [f"`{own.get('type', 'continuous_smc')}`"]
    if "preset" in own:
        words.append(f"preset `{own['preset']}`")
    if own.get("gains"):
        words.append("gains " + ", ".join(f"{k} = {v:g}" for k, v in own["gains"].items()))
    return ", ".join(words)


def gains_used(c: ControllerSpec) -> str:
    """What a suite's controller runs with: its type and preset, every gain's value (the preset's,
    then the suite's or the tuning's overrides, marked), and the source of the preset's values."""
    cls = controller_class(c.type)
    preset = c.preset or cls.DEFAULT_PRESET
    values = {**cls.PRESETS.get(preset, {}), **c.gains}
    shown = ", ".join(f"{k} = {v:g}" + (" (set here)" if k in c.gains else "") if isinstance(v, (int, float))
                      else f"{k} = {v!r}" for k, v in values.items())
    source = cls.GAINS_SOURCE
    if isinstance(source, dict):  # a source per preset
        source = source.get(preset, "")
    return f"`{c.type}`, preset `{preset}`" + (f": {shown}" if shown else "") + (f" — {source}" if source else "")


def _report(suite: Suite, rows: list[dict], elapsed: float, tuned=None) -> str:
    lines = [f"# Comparison suite `{suite.name}`", "", " ".join(suite.description.split()), "",
             f"{len(rows)} runs in {elapsed:.1f} s. Every metric is better when smaller; the best value of each "
             "column in a scenario is in **bold** (— : not defined for that controller or scenario).", ""]
    lines += ["| metric | unit | meaning |", "|---|---|---|"]
    lines += [f"| {m} | {u} | {d} |" for m, u, d in METRICS]
    for s in suite.scenarios:
        sr = [r for r in rows if r["scenario"] == s.label]
        scen = s.scenario
        mode = (f"sampled at {scen.control_rate:g} Hz" if scen.control == "sampled" else "continuous-time control")
        lines += ["", f"## {s.label}", "", " ".join(scen.description.split()),
                  f"({scen.integrator}, dt = {scen.dt:g} s, {scen.duration:g} s, {mode})", ""]
        own = _own_controller(scen)
        if own:
            lines += [f"Here each row runs the controller and gains its label names (listed under “How the gains "
                      f"were chosen”), not the scenario file's own controller ({own}), which applies only when the "
                      "scenario runs alone.", ""]
        cols = [m[0] for m in METRICS]
        best = {}
        for col in cols:
            vals = [r[col] for r in sr if isinstance(r[col], float) and math.isfinite(r[col]) and r["status"] == "ok"]
            best[col] = min(vals) if vals else None
        lines.append("| controller | status | " + " | ".join(cols) + " |")
        lines.append("|---|---|" + "---|" * len(cols))
        for r in sr:
            cells = []
            for col in cols:
                txt = _fmt(r[col])
                cells.append(f"**{txt}**" if best[col] is not None and r[col] == best[col] else txt)
            lines.append(f"| {md_cell(r['controller'])} | {md_cell(r['status'])} | " + " | ".join(cells) + " |")
        f = _files.safe_name(s.label)
        lines.append(f"\n![{s.label} error]({f}_error.png) ![{s.label} torque]({f}_torque.png)")
    lines += ["", "## How the gains were chosen", ""]
    if tuned:
        lines += [f"**Tuned gains**: the gains of {', '.join(tuned[1])} come from `so3control tune` in `{tuned[0]}` "
                  f"(its `best.toml`, `report.md`: one objective and one budget for every controller tuned); the "
                  "others keep their defaults. The gains are the same in every scenario.", ""]
    else:
        lines += ["Every controller runs with its default gains, the same in every scenario (no per-scenario "
                  "tuning). Defaults were set so that each settles the paper's 38.2° step in a comparable time."]
    lines += ["Where a scenario named `paper` is in the suite, its settling times are:", ""]
    ref = [r for r in rows if r["scenario"] == "paper"]
    if ref:
        first = next((r for r in ref if r["controller"].startswith("paper")), ref[0])
        base = first["settling_time"]
        for r in ref:
            ratio = r["settling_time"] / base if base else math.nan
            lines.append(f"- {r['controller']}: {_fmt(r['settling_time'])} s ({_fmt(ratio)} × {first['controller']})")
    lines += ["", "The gains each row uses, and where they come from:", ""]
    for c in suite.controllers:
        lines.append(f"- {c.label}: {gains_used(c)}.")
    lines += ["", "Notes:", "",
              "- The paper's controller integrates its torque; under actuator limits it is fed the torque "
              "actually applied, so its differentiator estimates the disturbance, not the actuator's shortfall. "
              "The paper's law has no anti-windup (`k_aw = 0`); the variant with `k_aw` > 0 pulls the integrated "
              "torque back to the applied one.",
              "- With a discontinuous torque (the sign-function sliding mode) in continuous-time RK4 runs, the four "
              "stages can alternate ±K and average out, so its chattering index there is a lower bound; sampled "
              "scenarios show it as a flight controller would.",
              "- Results after the transient depend on round-off through the sign functions: compare by bands."]
    types = {c.type for c in suite.controllers}
    if {"ablation_estimator_pd", "ablation_sliding_only"} & types:
        lines.append("- The ablation of the paper's law: `ablation_estimator_pd` is its Levant differentiator's d̄ "
                     "fed to "
                     "the geometric PD (the estimator without the terminal sliding mode), `ablation_sliding_only` its "
                     "terminal sliding mode with d̄ = 0 (the sliding mode without the estimator), both built from the "
                     "paper's own functions. Against `continuous_smc` and `geometric_pd`, they tell what each half "
                     "contributes.")
    if "indi" in types:
        lines.append("- INDI is fed only the gyro and its own first-order actuator model (time constant `tau_act`); "
                     "its d̄ is what its increment cancels, the Butterworth-filtered disturbance.")
    if "indi_rotor" in types:
        lines.append("- The rotor-level INDI (`indi_rotor`) solves the increment for the four rotor speeds of its "
                     "quad_x mixer model (the `quad_x` defaults, clipped at their rotor limits), so on scenarios with "
                     "other actuators it still believes in those rotors; `crazyflie_feedback` reads the rotor speeds "
                     "from the torque the actuators deliver.")
    if "eso_geometric" in types:
        lines.append("- The ESO (`eso_geometric`) is fed its own command by default; `lee2010_gao_applied` feeds it "
                     "the torque the actuators deliver (ADRC's anti-windup), so it does not read a saturation or a "
                     "motor lag as disturbance.")
    return "\n".join(lines) + "\n"
