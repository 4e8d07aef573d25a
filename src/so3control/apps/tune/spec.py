"""A tuning spec: its parsing, its validation and the ``Tune`` it describes.

The format is described in full in ``docs/tune-spec.md``. In short::

    name = "paper_differentiator"
    seed = 0
    samples = 16                   # robustness samples per candidate (the same for every candidate)
    scenario = "paper"             # or scenarios = ["paper", "my.toml"], or suite = "standard"
    [scenario_overrides]           # dotted keys set on every scenario
    "simulation.dt" = 1e-3
    [controller]                   # the controller tuned (or [[controller]] tables with a label each)
    type = "continuous_smc"
    preset = "paper"               # the starting point
    [[gain]]                       # the free gains (``space``)
    name = "k_a"
    low = 0.5
    high = 20.0
    log = true
    [[param]]                      # the robustness draws: a sweep's [[param]] (docs/sweep-spec.md)
    key = "plant.J"
    dist = "scale_per_axis"
    low = 0.8
    high = 1.2
    [[objective]]                  # one, or several for a Pareto front (``objective``)
    metric = "rms_error_deg"
    statistic = "mean"
    [constraints]
    no_divergence = true
    [search]
    sampler = "tpe"                # tpe | cmaes | random (one objective); nsga2 | motpe (several)
    trials = 200
    batch = 8
    [validation]
    samples = 64

Each scenario becomes a ``so3control.apps.sweep.Sweep`` with the tuned controller, the draws and
``samples + validation.samples`` trials: sample k of every candidate is trial k of that sweep
(seed ``SeedSequence(seed, spawn_key=(k,))``), so every candidate runs on the same samples (common
random numbers) and differs from the others only by its gains; the validation samples are the
trials after them, which the search never sees.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import warnings
from pathlib import Path

from so3control import _files
from so3control._text import suggest
from so3control.apps.sweep import spec as sweep_spec
from so3control.apps.tune.objective import (
    LOG_METRICS,
    Constraint,
    Objective,
    parse_constraints,
    parse_objectives,
)
from so3control.apps.tune.space import Space, parse_space
from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.validate import check_keys, string, table

FORMAT = 1
SPEC_KEYS = ("name", "description", "seed", "samples", "scenario", "scenarios", "suite", "scenario_overrides",
             "param", "controller", "gain", "objective", "constraints", "constraint", "search", "validation",
             "pareto", "metrics", "limits")
SEARCH_KEYS = ("sampler", "trials", "batch", "startup_trials")
VALIDATION_KEYS = ("samples", "claims")
PARETO_KEYS = ("choose",)
SINGLE_SAMPLERS = ("tpe", "cmaes", "random")
MULTI_SAMPLERS = ("nsga2", "motpe", "random")
DEFAULT_BATCH = 8
# [limits]: the largest tune accepted unless the spec raises them (not part of its identity).
# samples + validation.samples runs per candidate and scenario, search.trials candidates, and the
# largest exponent of a pair gain (its admissible pairs are enumerated: ~max²/8 of them).
LIMITS_KEYS = ("max_samples", "max_trials", "max_pair")
DEFAULT_LIMITS = {"max_samples": 10_000, "max_trials": 100_000, "max_pair": 199}


@dataclasses.dataclass(frozen=True)
class Case:
    """One scenario of the spec: its label and the sweep whose trials are its samples."""

    label: str
    sweep: sweep_spec.Sweep


@dataclasses.dataclass(frozen=True)
class StudySpec:
    """One controller tuned: its label, its search space and its scenarios."""

    label: str
    space: Space
    cases: tuple[Case, ...]

    @property
    def slug(self) -> str:
        return _files.safe_name(self.label)


@dataclasses.dataclass(frozen=True)
class Tune:
    name: str
    description: str
    seed: int
    samples: int
    validation_samples: int
    claims: bool
    studies: tuple[StudySpec, ...]
    objectives: tuple[Objective, ...]
    no_divergence: bool
    constraints: tuple[Constraint, ...]
    sampler: str
    trials: int
    batch: int
    startup_trials: int
    choose: str
    raw: dict  # the parsed spec, with scenario files inlined (its identity)
    max_trials: int = DEFAULT_LIMITS["max_trials"]  # [limits] (not part of the identity)

    @property
    def multi(self) -> bool:
        return len(self.objectives) > 1

    @property
    def needs_log(self) -> bool:
        metrics = [o.metric for o in self.objectives] + [c.metric for c in self.constraints]
        return any(m in LOG_METRICS for m in metrics)

    def normalized(self) -> dict:
        """Everything that decides the study (its budget `search.trials` and the free text excluded:
        a larger budget continues the same study)."""
        out = copy.deepcopy(self.raw)
        for k in ("name", "description", "limits"):
            out.pop(k, None)
        out.get("search", {}).pop("trials", None)
        return out

    @property
    def digest(self) -> str:
        return digest_of(self.normalized())

    def with_trials(self, trials: int) -> Tune:
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
            raise InputError(f"--trials must be a whole number ≥ 1, got {trials!r}")
        if trials > self.max_trials:
            raise InputError(f"--trials {trials:,} is more than `limits.max_trials` = {self.max_trials:,}; "
                             "ask for fewer, or raise `max_trials` in the spec's [limits] table")
        return dataclasses.replace(self, trials=trials)


def digest_of(normalized: dict) -> str:
    """sha256 of a normalized spec, the format and the package version."""
    from so3control._version import __version__

    text = json.dumps({"format": FORMAT, "version": __version__, "spec": normalized},
                      sort_keys=True, allow_nan=False, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _int(where: str, v, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise InputError(f"`{where}` must be a whole number ≥ {low}, got {v!r}")
    return v


def _inline_scenario(name, base_dir: Path | None) -> dict:
    """A scenario (built-in name or path relative to the spec) as a table, so the spec's identity
    holds the scenario itself."""
    if isinstance(name, dict):
        return sc.from_dict(copy.deepcopy(name), source="scenario (inline)").raw
    if not isinstance(name, str):
        raise InputError(f"a scenario must be a built-in name, a path or a table, got {name!r}")
    p = Path(name)
    if base_dir is not None and not p.is_absolute() and _files.exists(base_dir / p):
        p = base_dir / p
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load(p if _files.exists(p) else name).raw


def _scenarios(raw: dict, base_dir: Path | None) -> tuple[list[tuple[str, dict]], object]:
    """(label, scenario table) of every scenario, and the suite (or None)."""
    given = [k for k in ("scenario", "scenarios", "suite") if k in raw]
    if len(given) != 1:
        raise InputError("give exactly one of `scenario` (a name, path or table), `scenarios` (a list) or "
                         f"`suite` (a comparison suite), got {given or 'none'}")
    if "suite" in raw:
        from so3control.apps.compare import load_suite

        suite = load_suite(raw["suite"])
        return [(s.label, s.scenario.raw) for s in suite.scenarios], suite
    items = [raw["scenario"]] if "scenario" in raw else raw["scenarios"]
    if not isinstance(items, list) or not items:
        raise InputError("`scenarios` must be a non-empty list of scenario names, paths or tables")
    out = []
    for i, s in enumerate(items):
        try:
            table = _inline_scenario(s, base_dir)
        except InputError as e:
            raise InputError(f"scenario {s if isinstance(s, str) else i!r}: {e}") from None
        out.append((table.get("name", f"scenario{i}"), table))
    labels = [lab for lab, _ in out]
    if len(set(labels)) != len(labels):
        raise InputError(f"scenario names repeat: {labels}; give each scenario a distinct `name`")
    return out, None


def _case(label: str, table: dict, ctrl: dict, raw: dict, trials: int) -> Case:
    from so3control.apps.compare import ControllerSpec, with_controller

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scen = with_controller(sc.from_dict(copy.deepcopy(table), source=label),
                                ControllerSpec(label, ctrl["type"], ctrl.get("preset"), dict(ctrl.get("gains", {}))))
        d = {"scenario": scen.raw, "trials": trials, "seed": raw.get("seed", 0), "param": raw.get("param", []),
             "scenario_overrides": raw.get("scenario_overrides", {}), "metrics": raw.get("metrics", {}),
             "limits": {"max_trials": 10**7}}
        try:
            sweep = sweep_spec.from_dict(d, source=label)
        except InputError as e:
            raise InputError(f"scenario {label!r}: {e}") from None
    return Case(label, sweep)


def _limits(raw: dict, check: bool) -> dict:
    lim = table("limits", raw.get("limits", {}), "[limits] max_samples = 100000")
    check_keys("limits.", lim, LIMITS_KEYS)
    out = {k: _int(f"limits.{k}", lim.get(k, v), 1) for k, v in DEFAULT_LIMITS.items()}
    if not check:  # a spec checked already (from_normalized, in a worker): its limits were met
        out = {k: 2**62 for k in out}
    return out


def _within(where: str, value: int, limits: dict, key: str, what: str) -> None:
    if value > limits[key]:
        raise InputError(f"`{where}` = {value:,} is more than `limits.{key}` = {limits[key]:,} ({what}); "
                         f"give fewer, or raise `{key}` in the spec's [limits] table if you mean it")


def from_dict(raw: dict, source: str = "<dict>", base_dir: Path | None = None, check_limits: bool = True) -> Tune:
    """Validate a parsed tuning spec (as from TOML) and build the ``Tune``."""
    if not isinstance(raw, dict):
        raise InputError(f"{source}: a tuning spec must be a table of keys")
    sweep_spec.check_finite("", raw)
    check_keys("", raw, SPEC_KEYS)
    raw = copy.deepcopy(raw)
    limits = _limits(raw, check_limits)
    for k in ("name", "description"):
        if k in raw:
            string(k, raw[k])
    seed = _int("seed", raw.get("seed", 0), 0)
    samples = _int("samples", raw.get("samples", 1), 1)
    _within("samples", samples, limits, "max_samples", "runs per candidate and scenario")
    val = raw.get("validation", {})
    check_keys("validation.", val, VALIDATION_KEYS)
    n_val = _int("validation.samples", val.get("samples", 4 * samples), 0)
    _within("samples + validation.samples", samples + n_val, limits, "max_samples",
            "runs per candidate and scenario")
    claims = val.get("claims", False)
    if not isinstance(claims, bool):
        raise InputError(f"`validation.claims` must be true or false, got {claims!r}")

    scenarios, suite = _scenarios(raw, base_dir)
    for k in ("scenario", "scenarios"):
        if k in raw:
            raw[k] = [t for _, t in scenarios] if k == "scenarios" else scenarios[0][1]
    if "suite" in raw:
        raw["suite_scenarios"] = [{"label": lab, "scenario": t} for lab, t in scenarios]

    ctrl_raw = raw.get("controller")
    if ctrl_raw is None:
        raise InputError(f"{source}: `controller` is required: [controller] type = ..., preset = ... "
                         "and its free gains in [[gain]]")
    if isinstance(ctrl_raw, dict):
        if "gain" in ctrl_raw:
            raise InputError("with one [controller] table give its free gains as top-level [[gain]] tables")
        ctrls = [(ctrl_raw, raw.get("gain"))]
    elif isinstance(ctrl_raw, list):
        if "gain" in raw:
            raise InputError("with several [[controller]] tables give each its free gains in [[controller.gain]]")
        ctrls = [(c, c.get("gain") if isinstance(c, dict) else None) for c in ctrl_raw]
    else:
        raise InputError("`controller` must be a table ([controller]) or a list ([[controller]])")
    if not ctrls:
        raise InputError("`controller` lists no controller")
    studies = []
    for i, (c, gains) in enumerate(ctrls):
        where = "" if isinstance(ctrl_raw, dict) else f"controller[{i}]."
        space = parse_space(c, gains, where, max_pair=limits["max_pair"])
        label = string(f"{where or 'controller.'}label", c.get("label"), optional=True) or "/".join(
            x for x in (space.controller_type, space.preset) if x)
        only = c.get("only")
        labels = [lab for lab, _ in scenarios]
        if only is not None:
            if not isinstance(only, list) or not all(isinstance(o, str) and o in labels for o in only):
                raise InputError(f"`{where}only` = {only!r} must list scenarios of this spec: {', '.join(labels)}")
        cases = tuple(_case(lab, t, {"type": space.controller_type, "preset": space.preset, "gains": space.fixed},
                            raw, samples + n_val) for lab, t in scenarios if only is None or lab in only)
        studies.append(StudySpec(label, space, cases))
    labels = [s.label for s in studies]
    if len(set(labels)) != len(labels):
        raise InputError(f"controller labels repeat: {labels}; give each [[controller]] a distinct `label`")
    _files.distinct_names(labels, "controller")  # each study's folder and figures are named by its label

    # the scenarios' own in-loop metrics ([[metric]]) that every case has: objectives may name them
    own = set.intersection(*(set(case.sweep.base.metric_names) for st in studies for case in st.cases))
    own = tuple(sorted(own))
    objectives = parse_objectives(raw.get("objective"), own)
    no_div, constraints = parse_constraints(raw.get("constraints", {}), raw.get("constraint"), own)

    search = raw.get("search", {})
    check_keys("search.", search, SEARCH_KEYS)
    multi = len(objectives) > 1
    allowed = MULTI_SAMPLERS if multi else SINGLE_SAMPLERS
    sampler = search.get("sampler", "motpe" if multi else "tpe")
    if sampler not in allowed:
        kind = "several objectives (a Pareto front)" if multi else "one objective"
        raise InputError(f"`search.sampler` = {sampler!r} is not a sampler for {kind}" + suggest(sampler, allowed))
    trials = _int("search.trials", search.get("trials", 100), 1)
    _within("search.trials", trials, limits, "max_trials", "candidates per controller")
    batch = _int("search.batch", search.get("batch", DEFAULT_BATCH), 1)
    n_free = max(len(s.space.gains) for s in studies)
    startup = _int("search.startup_trials", search.get("startup_trials", max(batch, 2 * n_free + 2)), 0)

    pareto = raw.get("pareto", {})
    check_keys("pareto.", pareto, PARETO_KEYS)
    choose = pareto.get("choose", "knee")
    metrics = [o.metric for o in objectives]
    if choose != "knee" and not (isinstance(choose, str) and choose.startswith("min:") and choose[4:] in metrics):
        raise InputError(f"`pareto.choose` = {choose!r}: give \"knee\" (the front point nearest the ideal point "
                         f"in objectives scaled to the front) or \"min:METRIC\" for one of {metrics}")
    name = str(raw.get("name", Path(source).stem if source.endswith(".toml") else source))
    return Tune(name=name, description=str(raw.get("description", "")), seed=seed, samples=samples,
                validation_samples=n_val, claims=claims, studies=tuple(studies), objectives=objectives,
                no_divergence=no_div, constraints=constraints, sampler=sampler, trials=trials, batch=batch,
                startup_trials=startup, choose=choose, raw=raw, max_trials=limits["max_trials"])


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> Tune:
    return from_dict(_files.parse_toml(text, source, base_dir), source, base_dir)


def builtin_names() -> list[str]:
    """Names of the tuning specs shipped with the package (``so3control/tunes/``)."""
    return _files.builtin_names("so3control.tunes")


def load(path_or_name) -> Tune:
    """A tuning spec from a TOML file, or a built-in one by name."""
    text, source, folder = _files.read(path_or_name, "so3control.tunes", "tuning spec")
    return loads(text, source=source, base_dir=folder)


def from_normalized(normalized: dict) -> Tune:
    """The spec again from ``Tune.normalized()`` (in a worker): scenarios are inline there."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = copy.deepcopy(normalized)
        if "suite_scenarios" in d:  # the suite's scenarios, inlined: no file is read again
            d.pop("suite", None)
            d["scenarios"] = [dict(s["scenario"], name=s["label"]) for s in d.pop("suite_scenarios")]
        d.setdefault("search", {})["trials"] = 1
        return from_dict(d, source="tune", check_limits=False)

