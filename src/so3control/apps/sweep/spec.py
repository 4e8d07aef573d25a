"""A sweep spec: its parsing, its validation and the ``Sweep`` it describes.

A spec (TOML) names a scenario, a number of trials (or a ``[grid]`` with ``repeats``), a root seed,
``[[param]]`` distributions, the success threshold and the settling band. Every error is an
``InputError`` naming the field and the fix, raised before anything runs. The format is described
in full in ``docs/sweep-spec.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import json
import math
import warnings
from pathlib import Path

import numpy as np

from so3control import _files
from so3control._text import suggest
from so3control.apps.sweep import sampling
from so3control.apps.sweep.sampling import AXES, GRID_ANGLE_KEY
from so3control.components._component import is_user_type
from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.loop.simulator import METRIC_NAMES
from so3control.validate import check_keys

# Version of the normalized spec and of the results directory. 2: the scenario's whole-valued
# floats are written as integers (duration = 2.0 is duration = 2), which changed most digests.
FORMAT = 2
SPEC_KEYS = ("name", "description", "scenario", "scenario_overrides", "trials", "repeats", "seed",
             "param", "grid", "success", "metrics", "limits")
SUCCESS_KEYS = ("max_final_error_deg",)
METRICS_KEYS = ("settle_threshold_deg",)
LIMITS_KEYS = ("max_trials", "max_table_mb")
DEFAULT_MAX_FINAL_ERROR_DEG = 1.0
# The largest sweep run() accepts unless the spec's [limits] raise them: the finished table is
# assembled in memory, and 10^6 trials of the paper's 20 s run take about 7 h on 2 cores.
DEFAULT_MAX_TRIALS = 1_000_000
DEFAULT_MAX_TABLE_MB = 1024.0
STRING_BYTES = 36  # estimated bytes of one string cell in memory (4-byte offset + ~32 characters)
ATTITUDE_KEYS = ("R", "quat_wxyz", "euler_zyx_deg")

# Distributions: name -> (required args, optional args with defaults).
DISTS = {
    "uniform_so3": ((), {"relative_to": "reference"}),
    "bounded_angle": (("max_deg",), {"min_deg": 0.0, "relative_to": "reference"}),
    "scale_per_axis": (("low", "high"), {}),
    "uniform": (("low", "high"), {"per_axis": False}),
    "loguniform": (("low", "high"), {"per_axis": False}),
    "normal": (("std",), {"mean": None, "per_axis": False}),
    "choice": (("values",), {}),
    "random_seed": ((), {}),
}
# Which distributions each kind of key takes.
KEY_DISTS = {
    "initial.attitude": ("uniform_so3", "bounded_angle"),
    "initial.Omega": ("normal", "uniform"),
    "plant.J": ("scale_per_axis",),
}
SCALAR_DISTS = ("uniform", "loguniform", "normal", "choice", "random_seed")
SECTION_KEYS_ALL = ("J", "R", "quat_wxyz", "euler_zyx_deg", "Omega", "project")  # special or not sweepable


# -- the spec -----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Param:
    """One random parameter: a key, a distribution name and its (normalized) arguments."""

    key: str
    dist: str
    args: dict

    @property
    def columns(self) -> list[tuple[str, str]]:
        """The (column name, type) pairs of the table's columns, each type "float64" or "string"."""
        if self.key == "initial.attitude":
            return [("initial.angle_deg", "float64")] + [(f"initial.axis_{a}", "float64") for a in AXES]
        if self.key == "initial.Omega":
            return [(f"initial.Omega_{a}", "float64") for a in AXES]
        if self.key == "plant.J":
            return [(f"plant.J_scale_{a}", "float64") for a in AXES]
        if self.dist == "choice":
            return [(self.key, _value_type(self.args["values"]))]
        if self.dist == "random_seed":
            return [(self.key, "int64")]
        if self.args.get("per_axis"):
            return [(f"{self.key}_{a}", "float64") for a in AXES]
        return [(self.key, "float64")]

    def normalized(self) -> dict:
        return {"key": self.key, "dist": self.dist, **self.args}


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep spec: the base scenario, the random parameters and the grid."""

    base: sc.Scenario
    params: tuple[Param, ...]
    grid: tuple[tuple[str, tuple], ...]
    trials: int | None
    repeats: int | None
    seed: int
    max_final_error_deg: float
    settle_threshold_deg: float | None
    name: str = "sweep"
    description: str = ""
    max_trials: int = DEFAULT_MAX_TRIALS  # [limits]: not part of the identity (digest)
    max_table_mb: float = DEFAULT_MAX_TABLE_MB

    # -- identity ---------------------------------------------------------------------------

    @property
    def n_trials(self) -> int:
        if self.grid:
            return math.prod(len(v) for _, v in self.grid) * self.repeats
        return self.trials

    def normalized(self) -> dict:
        """The spec with defaults filled in and the scenario inlined: itself a valid spec."""
        out = {"scenario": _whole_numbers_as_int(copy.deepcopy(self.base.raw)), "seed": self.seed}
        if self.grid:
            out["repeats"] = self.repeats
            out["grid"] = [{"key": k, "values": list(v)} for k, v in self.grid]
        else:
            out["trials"] = self.trials
        out["param"] = [p.normalized() for p in self.params]
        out["success"] = {"max_final_error_deg": self.max_final_error_deg}
        out["metrics"] = {} if self.settle_threshold_deg is None else \
            {"settle_threshold_deg": self.settle_threshold_deg}
        return out

    @property
    def digest(self) -> str:
        """sha256 of the normalized spec (name and description excluded) and the package version."""
        from so3control._version import __version__

        text = json.dumps({"format": FORMAT, "version": __version__, "spec": self.normalized()},
                          sort_keys=True, allow_nan=False, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def replace(self, **changes) -> Sweep:
        """A copy with fields changed (e.g. ``trials=100``), validated again."""
        d = self.normalized()
        d["name"], d["description"] = self.name, self.description
        d["limits"] = {"max_trials": self.max_trials, "max_table_mb": self.max_table_mb}
        for k, v in changes.items():
            if k == "trials" and self.grid:
                raise InputError("this sweep has a [grid]: change `repeats`, not `trials`")
            d[k] = v
        return from_dict(d, source=f"{self.name} (changed)")

    def check_size(self) -> None:
        """Refuse, before any work, a sweep larger than its [limits]: the number of trials and the
        estimated memory of its table (assembled in memory when the sweep ends)."""
        n = self.n_trials
        field = "grid points × `repeats`" if self.grid else "`trials`"
        if n > self.max_trials:
            raise InputError(f"this sweep has {n:,} trials ({field}), more than `limits.max_trials` = "
                             f"{self.max_trials:,}; run fewer, or raise `max_trials` in the spec's [limits] table")
        mb = n * self.row_bytes() / 2**20
        if mb > self.max_table_mb:
            raise InputError(f"the table of this sweep's {n:,} trials ({field}) would take about {mb:,.3g} MB of "
                             f"memory ({self.row_bytes()} bytes a trial), more than `limits.max_table_mb` = "
                             f"{self.max_table_mb:g}; run fewer trials, or raise `max_table_mb` in the spec's "
                             "[limits] table")

    def row_bytes(self) -> int:
        """Estimated bytes of one row of the table in memory."""
        size = {"int64": 8, "float64": 8, "bool": 1, "string": STRING_BYTES}
        return sum(size[t] for _, t in self.schema())

    # -- table layout -----------------------------------------------------------------------

    def param_columns(self) -> list[tuple[str, str]]:
        cols = []
        for key, values in self.grid:
            if key == GRID_ANGLE_KEY:
                cols += [(GRID_ANGLE_KEY, "float64")] + [(f"initial.axis_{a}", "float64") for a in AXES]
            else:
                cols.append((key, _value_type(values)))
        for p in self.params:
            cols += p.columns
        return cols

    def schema(self) -> list[tuple[str, str]]:
        """Every column of trials.parquet with its type, in order."""
        cols = [("trial", "int64"), ("seed", "int64"), ("status", "string"), ("success", "bool")]
        if self.grid:
            cols += [("grid_point", "int64"), ("repeat", "int64")]
        cols += self.param_columns()
        cols.append(("initial_error_deg", "float64"))
        cols += [(m, "float64") for m in metric_names(self)]
        cols.append(("message", "string"))
        return cols

    # -- one trial (see ``sampling``) ---------------------------------------------------------

    def trial_seed(self, k: int) -> int:
        """The seed of trial k's generator: SeedSequence(seed, spawn_key=(k,)), 63 bits."""
        return sampling.trial_seed(self.seed, k)

    def draw(self, k: int):
        """Trial k's sampled values: (columns, scenario overrides, attitude draw, Omega0, J scales)."""
        return sampling.draw(self, k)

    def prepare(self, k: int):
        """Trial k as (row so far, scenario, keyword arguments of ``Scenario.run``)."""
        return sampling.prepare(self, k)


def _whole_numbers_as_int(x):
    """The scenario with every whole-valued float written as an int (2.0 -> 2), so that numbers
    that mean the same run give the same spec and digest. The scenario reads every float key with
    float() and requires ints where it takes only ints (seeds, delay periods), so this changes no
    run. (Grid and choice values are not the scenario's: their type is their column's type.)"""
    if isinstance(x, dict):
        return {k: _whole_numbers_as_int(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_whole_numbers_as_int(v) for v in x]
    if isinstance(x, float) and x.is_integer() and abs(x) < 2.0**53:
        return int(x)
    return x


def _value_type(values) -> str:
    """Column type of a list of grid or choice values (all strings, all whole numbers, or numbers)."""
    if isinstance(values[0], str):
        return "string"
    return "int64" if all(isinstance(v, int) for v in values) else "float64"


def _values(where: str, values) -> list:
    """Grid or choice values: all strings, all integers (kept, e.g. delay periods) or all numbers."""
    if not isinstance(values, list) or not values:
        raise InputError(f"`{where}` must be a non-empty list of values, got {values!r}")
    if all(isinstance(v, str) for v in values):
        return list(values)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return list(values)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values]
    raise InputError(f"`{where}` must hold all numbers or all strings, got {values!r}")


def metric_names(sweep: Sweep | None = None) -> list[str]:
    """Names of the per-run metrics a sweep's table holds, in order: the simulator's
    (``simulator.METRIC_NAMES``, the keys of ``SimulationResult.loop_metrics``), then the base
    scenario's own in-loop metrics (``[[metric]]``)."""
    own = list(sweep.base.metric_names) if sweep is not None else []
    return list(METRIC_NAMES) + own


# -- parsing and validation ---------------------------------------------------------------------


def _closest(word: str, options) -> str:
    """'; did you mean `key`?' for the closest dotted key (``check_keys``'s wording), else the valid ones."""
    close = difflib.get_close_matches(str(word), sorted(options), n=1, cutoff=0.5)
    return f"; did you mean `{close[0]}`?" if close else f"; valid: {', '.join(sorted(options))}"


def check_finite(where: str, value) -> None:
    """Reject NaN and Inf anywhere in a spec value."""
    if isinstance(value, dict):
        for k, v in value.items():
            check_finite(f"{where}.{k}" if where else k, v)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            check_finite(f"{where}[{i}]", v)
    elif isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"`{where}` is {value}: NaN and Inf are not allowed; give a finite number")


def _number(where: str, v, positive=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"`{where}` must be a number, got {v!r}")
    if integer and (not isinstance(v, int) and not float(v).is_integer()):
        raise InputError(f"`{where}` must be a whole number, got {v!r}")
    if positive and v <= 0:
        raise InputError(f"`{where}` must be positive, got {v!r}")
    return int(v) if integer else float(v) + 0.0  # -0.0 is 0.0 (numpy's uniform(0.0, -0.0) fails)


def _drawable_range(w: str, lo, hi) -> None:
    """high − low (per axis) must be a finite float: numpy's uniform overflows otherwise, mid-sweep."""
    with np.errstate(over="ignore"):
        span = np.asarray(hi, float) - np.asarray(lo, float)
    if not np.all(np.isfinite(span)):
        raise InputError(f"`{w}high` − `{w}low` overflows a float (the bounds span more than ~1.8e308); "
                         "give narrower bounds")


def _drawable_normal(w: str, mean, std) -> None:
    """mean ± 40 std must be finite: a draw beyond a float is an inf, not a number."""
    with np.errstate(over="ignore"):
        edge = np.abs(np.asarray(mean, float)) + 40.0 * np.asarray(std, float)
    if not np.all(np.isfinite(edge)):
        raise InputError(f"`{w}mean` ± `{w}std` reaches beyond a float (|mean| + 40 std overflows); "
                         "give a smaller mean or std")


def _vec_or_number(where: str, v, nonneg=False) -> float | list[float]:
    if isinstance(v, list):
        if len(v) != 3:
            raise InputError(f"`{where}` must be a number or 3 numbers (x, y, z), got {v!r}")
        out = [_number(f"{where}[{i}]", x) for i, x in enumerate(v)]
    else:
        out = _number(where, v)
    if nonneg and np.any(np.asarray(out) < 0):
        raise InputError(f"`{where}` must be ≥ 0, got {v!r}")
    return out


def _flatten(prefix: str, d: dict) -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(key, v))
        else:
            out[key] = v
    return out


def _scalar_keys(base: sc.Scenario) -> list[str]:
    """Dotted scenario keys that a scalar distribution or a grid may set (read from the scenario
    module's own key tables, so new scenario keys become sweepable without a change here)."""
    skip = {"plant": set(SECTION_KEYS_ALL), "initial": set(SECTION_KEYS_ALL),
            "controller": {"type", "gains", "J"}, "simulation": {"log_interval"}}
    keys = []
    for section, allowed in sc.SECTION_KEYS.items():
        table = base.raw.get(section, {})
        if section in sc.USER_SLOTS and is_user_type(table.get("type")):
            continue  # a user's component: its own keys, below
        keys += [f"{section}.{k}" for k in sorted(allowed) if k not in skip.get(section, ()) and k != "type"]
    keys += [f"controller.gains.{f}" for f in base.controller.GainsType.__dataclass_fields__]
    def own(prefix: str, table: dict) -> list[str]:  # a user's component: its table's numeric keys
        return [f"{prefix}.{k}" for k, v in sorted(table.items())
                if k != "type" and isinstance(v, (int, float)) and not isinstance(v, bool)]

    for i, d in enumerate(base.raw.get("disturbance", [])):
        if is_user_type(d.get("type")):
            keys += own(f"disturbance.{i}", d)
            continue
        keys += [f"disturbance.{i}.{k}" for k in sorted(sc.DISTURBANCE_KEYS.get(d.get("type"), ())) if k != "type"]
    ref = base.raw.get("reference", {})
    kind = ref.get("type", "constant")
    keys += own("reference", ref) if is_user_type(kind) else [
        f"reference.{k}" for k in sorted(sc.REFERENCE_KEYS.get(kind, ())) if k not in ("type", "terms", "project",
                                                                                       *ATTITUDE_KEYS)]
    for i, _ in enumerate(ref.get("terms", [])):
        keys += [f"reference.terms.{i}.{k}" for k in ("amplitude_deg", "frequency_hz", "phase_deg")]
    sens = base.raw.get("sensors", {})
    if is_user_type(sens.get("type")):
        keys += own("sensors", sens)
    act = base.raw.get("actuators", {})
    act_keys = sc.ACTUATOR_KEYS.get(act.get("type", "ideal"), ())
    keys += own("actuators", act) if is_user_type(act.get("type")) else [
        f"actuators.{k}" for k in sorted(act_keys) if k != "type"]
    return keys


def _current_value(base: sc.Scenario, key: str):
    """The scenario's value at a dotted key (gains from the controller), or None."""
    parts = key.split(".")
    if parts[:2] == ["controller", "gains"]:
        return getattr(base.controller.gains, parts[2], None)
    node = base.raw
    for p in parts:
        if isinstance(node, list):
            node = node[int(p)] if p.isdigit() and int(p) < len(node) else None
        elif isinstance(node, dict):
            node = node.get(p)
        else:
            return None
        if node is None:
            return None
    return node


def _try_value(base: sc.Scenario, where: str, key: str, value) -> None:
    """Raise an InputError naming ``where`` if the scenario rejects ``key = value``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            base.with_overrides({key: value})
    except InputError as e:
        raise InputError(f"{where}: `{key}` = {value!r} is rejected by the scenario: {e}") from None


def _base_scenario(raw_scenario, overrides: dict, base_dir: Path | None) -> sc.Scenario:
    """The scenario with the overrides applied, checked once: the overrides are applied to the
    parsed file, then the result is built (so only its own warnings are shown, not those of the
    scenario before the overrides, e.g. of a preset that an override replaces)."""
    raw, source = _raw_scenario(raw_scenario, base_dir)
    if not overrides:
        return sc.from_dict(raw, source)
    for key in overrides:
        head = key.split(".")[0]
        if head not in sc.TOP_KEYS:
            raise InputError(f"unknown key `scenario_overrides.{key}`{_closest(head, sc.TOP_KEYS)}")
    spec = copy.deepcopy(raw)
    if isinstance(spec.get("disturbance"), dict):
        spec["disturbance"] = [spec["disturbance"]]
    # Setting one attitude form replaces the others (the scenario accepts only one).
    for section in ("initial", "reference"):
        given = [k for k in ATTITUDE_KEYS if f"{section}.{k}" in overrides]
        if given and isinstance(spec.get(section), dict):
            for k in ATTITUDE_KEYS:
                if k not in given:
                    spec[section].pop(k, None)
    try:
        for key, value in overrides.items():
            sc._set_dotted(spec, key, value)
    except InputError as e:
        raise InputError(f"scenario_overrides: {e}") from None
    try:
        return sc.from_dict(spec, source=str(raw.get("name", Path(source).stem)))
    except InputError as e:
        with warnings.catch_warnings():  # the scenario's own error is named as its own
            warnings.simplefilter("ignore")
            sc.from_dict(raw, source)
        raise InputError(f"scenario_overrides: {e}") from None


def _raw_scenario(raw_scenario, base_dir: Path | None) -> tuple[dict, str]:
    """A sweep's `scenario`, parsed: a table, a path (relative to the spec's folder, then to the
    working one) or a built-in name."""
    if isinstance(raw_scenario, dict):
        return copy.deepcopy(raw_scenario), "scenario (inline)"
    if isinstance(raw_scenario, str):
        p = Path(raw_scenario)
        if base_dir is not None and not p.is_absolute() and _files.exists(base_dir / p):
            p = base_dir / p
        return sc.read_raw(p if _files.exists(p) else raw_scenario)
    raise InputError(f"`scenario` must be a built-in name, a path or a table, got {raw_scenario!r}")


def _param(i: int, raw: dict, base: sc.Scenario, scalar_keys: list[str]) -> Param:
    where = f"param[{i}]"
    if not isinstance(raw, dict):
        raise InputError(f"`{where}` must be a table ([[param]] key = ..., dist = ...)")
    for req in ("key", "dist"):
        if req not in raw:
            raise InputError(f"`{where}` needs `{req}`, e.g. key = \"initial.attitude\", dist = \"uniform_so3\"")
    key, dist = raw["key"], raw["dist"]
    valid_keys = list(KEY_DISTS) + scalar_keys
    if key not in valid_keys:
        hint = " (a grid axis only)" if key == GRID_ANGLE_KEY else ""
        raise InputError(f"`{where}.key` = {key!r} is not a parameter of this scenario{hint}"
                         f"{_closest(key, valid_keys)}")
    allowed = KEY_DISTS.get(key, SCALAR_DISTS)
    if dist not in allowed:
        raise InputError(f"`{where}.dist` = {dist!r} is not a distribution for `{key}`{suggest(dist, allowed)}")
    required, optional = DISTS[dist]
    check_keys(f"{where}.", raw, ("key", "dist", *required, *optional))
    for req in required:
        if req not in raw:
            raise InputError(f"`{where}` ({dist}) needs `{req}`")
    args = {**optional, **{k: v for k, v in raw.items() if k not in ("key", "dist")}}
    w = f"{where}."
    if "relative_to" in args and args["relative_to"] not in ("reference", "identity"):
        raise InputError(f"`{w}relative_to` must be \"reference\" or \"identity\", got {args['relative_to']!r}")
    if "per_axis" in args:
        if not isinstance(args["per_axis"], bool):
            raise InputError(f"`{w}per_axis` must be true or false, got {args['per_axis']!r}")
        if key in KEY_DISTS:
            args.pop("per_axis")  # initial.Omega is always per axis
    if dist == "bounded_angle":
        args["max_deg"] = _number(f"{w}max_deg", args["max_deg"])
        args["min_deg"] = _number(f"{w}min_deg", args["min_deg"])
        if not 0.0 <= args["min_deg"] <= args["max_deg"] <= 180.0:
            raise InputError(f"`{w}min_deg`, `{w}max_deg` must satisfy 0 ≤ min_deg ≤ max_deg ≤ 180, "
                             f"got {args['min_deg']:g}, {args['max_deg']:g}")
    elif dist == "scale_per_axis":
        lo, hi = _number(f"{w}low", args["low"], positive=True), _number(f"{w}high", args["high"], positive=True)
        if lo > hi:
            raise InputError(f"`{w}low` = {lo:g} > `{w}high` = {hi:g}; give low ≤ high")
        args.update(low=lo, high=hi)
    elif key == "initial.Omega":
        if dist == "normal":
            args["std"] = _vec_or_number(f"{w}std", args["std"], nonneg=True)
            if args["mean"] is not None:
                args["mean"] = _vec_or_number(f"{w}mean", args["mean"])
            _drawable_normal(w, base.Omega0 if args["mean"] is None else args["mean"], args["std"])
        else:
            args["low"], args["high"] = _vec_or_number(f"{w}low", args["low"]), _vec_or_number(f"{w}high", args["high"])
            if np.any(np.asarray(args["low"]) > np.asarray(args["high"])):
                raise InputError(f"`{w}low` > `{w}high`; give low ≤ high")
            _drawable_range(w, args["low"], args["high"])
    elif dist in ("uniform", "loguniform"):
        lo = _number(f"{w}low", args["low"], positive=dist == "loguniform")
        hi = _number(f"{w}high", args["high"], positive=dist == "loguniform")
        if lo > hi:
            raise InputError(f"`{w}low` = {lo:g} > `{w}high` = {hi:g}; give low ≤ high")
        _drawable_range(w, lo, hi)
        args.update(low=lo, high=hi)
        for v in (lo, hi):
            _try_value(base, where, key, [v] * 3 if args["per_axis"] else v)
    elif dist == "normal":
        args["std"] = _number(f"{w}std", args["std"])
        if args["std"] < 0:
            raise InputError(f"`{w}std` must be ≥ 0, got {args['std']:g}")
        if args["mean"] is None:
            cur = _current_value(base, key)
            if isinstance(cur, bool) or not isinstance(cur, (int, float)):
                raise InputError(f"`{where}` (normal) needs `mean`: the scenario has no number at `{key}`")
            args["mean"] = float(cur)
        args["mean"] = _number(f"{w}mean", args["mean"])
        _drawable_normal(w, args["mean"], args["std"])
        _try_value(base, where, key, [args["mean"]] * 3 if args["per_axis"] else args["mean"])
    elif dist == "random_seed":
        if not key.endswith(".seed"):
            raise InputError(f"`{where}.dist` = \"random_seed\" is for seed keys (e.g. `sensors.seed`, "
                             f"`disturbance.0.seed` of a gust), not `{key}`")
        _try_value(base, where, key, 0)
    elif dist == "choice":
        vals = _values(f"{w}values", args["values"])
        for v in vals:
            _try_value(base, where, key, v)
        args["values"] = vals
    return Param(key, dist, args)


def _grid(raw, base: sc.Scenario, scalar_keys: list[str]) -> tuple:
    if isinstance(raw, dict):
        items = list(_flatten("", raw).items())
    elif isinstance(raw, list):
        items = []
        for i, t in enumerate(raw):
            if not isinstance(t, dict):
                raise InputError(f"`grid[{i}]` must be a table with `key` and `values`")
            check_keys(f"grid[{i}].", t, ("key", "values"))
            if "key" not in t or "values" not in t:
                raise InputError(f"`grid[{i}]` needs `key` and `values`")
            items.append((t["key"], t["values"]))
    else:
        raise InputError("`grid` must be a table of key = [values] ([grid])")
    if not items:
        raise InputError("`grid` is empty; give at least one key = [values], or drop [grid]")
    valid = [GRID_ANGLE_KEY] + scalar_keys
    out = []
    for key, values in items:
        where = f"grid.{key}"
        if key not in valid:
            hint = "; use [[param]] for vector-valued keys" if key in KEY_DISTS else ""
            raise InputError(f"unknown grid key `{key}`{_closest(key, valid)}{hint}")
        vals = _values(where, values)
        if key == GRID_ANGLE_KEY:
            if isinstance(vals[0], str):
                raise InputError(f"`{where}` must hold numbers of degrees, got the string {vals[0]!r}; "
                                 "write the numbers without quotes, e.g. [10.0, 90.0]")
            vals = [float(v) for v in vals]
            if not all(0.0 <= v <= 180.0 for v in vals):
                raise InputError(f"`{where}` values must lie in [0, 180] degrees, got {values!r}")
        else:
            for v in vals:
                _try_value(base, f"`{where}`", key, v)
        out.append((key, tuple(vals)))
    return tuple(out)


MAX_WARNING_CONFIGURATIONS = 64  # beyond, the base scenario's own warnings are shown


def _trial_warnings(base: sc.Scenario, recorded: list, grid: tuple, params: tuple) -> list:
    """The warnings of what the trials run: of the base scenario with every grid and [[param]] key
    set, each to its values (a distribution to its ends), not of the base before them (the printed
    preset's k_c ≤ 1 when every trial switches to "levant"). Without such keys, or with more than
    MAX_WARNING_CONFIGURATIONS combinations, the base scenario's own."""
    import itertools

    axes = [(k, list(v)) for k, v in grid if k != GRID_ANGLE_KEY]
    for p in params:
        if p.key in KEY_DISTS or p.dist == "random_seed":  # attitude, rates, plant J; a seed judges nothing
            continue
        a = p.args
        ends = (list(a["values"]) if p.dist == "choice" else
                [a["mean"] - 2.0 * a["std"], a["mean"], a["mean"] + 2.0 * a["std"]] if p.dist == "normal" else
                [a["low"], a["high"]])
        axes.append((p.key, [[v] * 3 for v in ends] if a.get("per_axis") else ends))
    if not axes or math.prod(len(v) for _, v in axes) > MAX_WARNING_CONFIGURATIONS:
        return list(recorded)
    seen: dict = {}
    for values in itertools.product(*(v for _, v in axes)):
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            try:
                base.with_overrides(dict(zip((k for k, _ in axes), values)))
            except InputError:
                continue  # such trials are `invalid`, with their reason
        for w in got:
            seen.setdefault(str(w.message), w)
    return list(seen.values())


def from_dict(raw: dict, source: str = "<dict>", base_dir: Path | None = None) -> Sweep:
    """Validate a parsed sweep spec (as from TOML) and build the ``Sweep``."""
    if not isinstance(raw, dict):
        raise InputError(f"{source}: a sweep spec must be a table of keys")
    check_finite("", raw)
    check_keys("", raw, SPEC_KEYS)
    if "scenario" not in raw:
        raise InputError(f"{source}: `scenario` is required: a built-in name (e.g. \"paper\"), a path "
                         "relative to the spec file, or a table")
    overrides = raw.get("scenario_overrides", {})
    if not isinstance(overrides, dict):
        raise InputError("`scenario_overrides` must be a table ([scenario_overrides])")
    with warnings.catch_warnings(record=True) as base_warnings:  # shown below, if a trial runs what they judge
        warnings.simplefilter("always")
        base = _base_scenario(raw["scenario"], _flatten("", overrides), base_dir)
    scalar_keys = _scalar_keys(base)

    grid = ()
    if "grid" in raw:
        grid = _grid(raw["grid"], base, scalar_keys)
        if "trials" in raw:
            raise InputError("a sweep with a [grid] takes `repeats` (trials per grid point), not `trials`: "
                             "the number of trials is the number of grid points times repeats")
        repeats, trials = _number("repeats", raw.get("repeats", 1), positive=True, integer=True), None
    else:
        if "repeats" in raw:
            raise InputError("`repeats` counts trials per grid point and needs a [grid]; "
                             "without a grid give `trials`")
        if "trials" not in raw:
            raise InputError(f"{source}: `trials` is required (the number of random trials), or give a [grid]")
        trials, repeats = _number("trials", raw["trials"], positive=True, integer=True), None
    seed = _number("seed", raw.get("seed", 0), integer=True)
    if seed < 0:
        raise InputError(f"`seed` must be ≥ 0, got {seed}")

    items = raw.get("param", [])
    if isinstance(items, dict):
        items = [items]
    if not isinstance(items, list):
        raise InputError("`param` must be an array of tables ([[param]])")
    params = tuple(_param(i, p, base, scalar_keys) for i, p in enumerate(items))
    seen: dict[str, str] = {}
    for owner, cols in [(f"grid.{k}", [k] if k != GRID_ANGLE_KEY else ["initial.angle_deg"]) for k, _ in grid] + \
            [(f"param `{p.key}`", [c for c, _ in p.columns]) for p in params]:
        for c in cols:
            if c in seen:
                raise InputError(f"{owner} sets `{c}`, which {seen[c]} sets already; give each parameter once")
            seen[c] = owner

    succ = raw.get("success", {})
    if not isinstance(succ, dict):
        raise InputError("`success` must be a table ([success])")
    check_keys("success.", succ, SUCCESS_KEYS)
    thr = _number("success.max_final_error_deg", succ.get("max_final_error_deg", DEFAULT_MAX_FINAL_ERROR_DEG),
                  positive=True)
    met = raw.get("metrics", {})
    if not isinstance(met, dict):
        raise InputError("`metrics` must be a table ([metrics])")
    check_keys("metrics.", met, METRICS_KEYS)
    settle = met.get("settle_threshold_deg")
    if settle is not None:
        settle = _number("metrics.settle_threshold_deg", settle, positive=True)
    lim = raw.get("limits", {})
    if not isinstance(lim, dict):
        raise InputError("`limits` must be a table ([limits])")
    check_keys("limits.", lim, LIMITS_KEYS)
    max_trials = _number("limits.max_trials", lim.get("max_trials", DEFAULT_MAX_TRIALS), positive=True, integer=True)
    max_table_mb = _number("limits.max_table_mb", lim.get("max_table_mb", DEFAULT_MAX_TABLE_MB), positive=True)
    name = str(raw.get("name", Path(source).stem if source.endswith(".toml") else source))
    for w in _trial_warnings(base, base_warnings, grid, params):
        warnings.warn(w.message, w.category, stacklevel=2)
    return Sweep(base=base, params=params, grid=grid, trials=trials, repeats=repeats, seed=seed,
                 max_final_error_deg=thr, settle_threshold_deg=settle, name=name,
                 description=str(raw.get("description", "")), max_trials=max_trials, max_table_mb=max_table_mb)


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> Sweep:
    raw = _files.parse_toml(text, source, base_dir)
    return from_dict(raw, source, base_dir)


def builtin_names() -> list[str]:
    """Names of the sweep specs shipped with the package."""
    return _files.builtin_names("so3control.sweeps")


def load(path_or_name) -> Sweep:
    """A sweep spec from a TOML file, or a built-in one by name."""
    text, source, folder = _files.read(path_or_name, "so3control.sweeps", "sweep")
    return loads(text, source=source, base_dir=folder)

