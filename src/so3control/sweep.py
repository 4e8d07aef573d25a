"""Monte Carlo and grid sweeps of a scenario: many trials on every core, resumable, or on a cluster.

    so3control sweep SPEC --out DIR                  run (or resume) the sweep; DIR/trials.parquet, DIR/report.md
    so3control sweep SPEC --trial K --out DIR2      rerun trial K alone with its full log
    so3control sweep SPEC --out DIR --workers N     N local worker processes (default: all cores)
    so3control sweep SPEC --out DIR --scheduler tcp://host:8786    run the chunks on a Dask cluster

SPEC is a TOML file or the name of a built-in sweep (``so3control/sweeps/*.toml``).

Sweep spec
----------
Top-level keys::

    name, description           free text (not part of the spec's identity)
    scenario = "paper"          a built-in scenario name, a path relative to the spec file, or an
                                inline table holding a whole scenario
    trials = 10000              number of random trials (without [grid])
    repeats = 4                 trials per grid point (with [grid]; the total is points x repeats)
    seed = 0                    root seed (default 0, so a spec always means the same trials)
    [scenario_overrides]        dotted scenario keys set before sampling, e.g.
                                "controller.preset" = "levant", "simulation.dt" = 1e-3
    [success]  max_final_error_deg = 1.0
                                a trial succeeds when it did not diverge and its final attitude
                                error (at the end of the run) is below this [deg]
    [metrics]  settle_threshold_deg = 1.0
                                band of the settling and recovery times [deg]; default the
                                simulator's (2 % of the initial error, 0.1° for runs starting within 5°)

Random parameters, one ``[[param]]`` table each, drawn independently for every trial::

    key = "initial.attitude"  dist = "uniform_so3"                 Haar-uniform on SO(3)
    key = "initial.attitude"  dist = "bounded_angle"  max_deg = 170  (min_deg = 0)
                              angle uniform in [min_deg, max_deg], axis uniform on the sphere
        both take relative_to = "reference" (default: R0 = R_d(0) exp(angle hat(axis)), so the
        angle is the initial attitude error) or "identity" (R0 = exp(angle hat(axis))); the drawn
        R0 replaces the scenario's initial attitude.
    key = "initial.Omega"     dist = "normal"  std = 0.5  (mean = the scenario's Omega) [rad/s]
                              dist = "uniform" low = -1  high = 1; per axis (numbers or 3-vectors)
    key = "plant.J"           dist = "scale_per_axis"  low = 0.7  high = 1.3
                              J -> S^½ J S^½ with S = diag(s), s_i uniform in [low, high] (a
                              diagonal J has its entries scaled by s_i). Only the plant changes: the
                              controller keeps its model of J (the scenario's controller.J or plant.J).
    key = any scalar scenario key, e.g. "controller.gains.k_o", "controller.preset",
          "controller.J_scale", "disturbance.0.amplitude", "disturbance.0.frequency_hz",
          "disturbance.0.onset", "sensors.gyro_noise_std", "actuators.tau_max", "simulation.dt":
          dist = "uniform"     low, high
          dist = "loguniform"  low, high (both > 0; uniform in log)
          dist = "normal"      std, mean (default the scenario's value)
          dist = "choice"      values = [...] (numbers or strings, e.g. presets), equally likely
          dist = "random_seed" for seed keys ("sensors.seed", "disturbance.0.seed" of a gust):
                               a fresh noise seed per trial, drawn from the trial's generator
          per_axis = true draws three independent values (x, y, z) for vector keys such as
          disturbance amplitudes.
    An unknown key is an error naming the closest key this scenario has (its gains, its
    disturbance terms, its actuator, ...).

A grid, trials at every combination of values (first key varies slowest), ``repeats`` trials each
(the random parameters are drawn for every trial)::

    [grid]
    "initial.angle_deg" = [10, 60, 120, 170]     the initial error angle [deg], axis drawn per trial
    "controller.gains.k_o" = [2.0, 4.0, 8.0]     any scalar scenario key

(or ``[[grid]] key = "..." values = [...]``, one table per axis). Trial k of a grid sweep is grid
point k // repeats, repeat k % repeats.

Spec errors are ``InputError``: unknown keys and distributions name the closest valid one, NaN and
Inf are rejected, bounds and every grid value are checked against the scenario before anything runs.

Trials and seeds
----------------
Trial k draws its parameters from ``numpy.random.default_rng(seed_k)`` with
``seed_k = SeedSequence(seed, spawn_key=(k,))`` reduced to 63 bits; seed_k is stored in the table.
A trial depends only on (spec, k): not on the chunking, the worker count or the cluster, so
``--trial K`` reruns it exactly. Each trial is one ``simulate`` call with a one-row log
(``log_interval`` = the run's length); its metrics are the simulator's in-loop metrics
(``simulator.LOOP_METRICS`` and the derived settling, recovery, RMS and final errors).
Status is "ok", "diverged" (the simulator's status; its message says when) or "invalid" (the
drawn values were rejected by the scenario, e.g. a normal draw of a negative gain; the message says
why). ``success`` = status "ok" and final_error_deg < max_final_error_deg. A diverged trial has no
settling or recovery time (NaN), and its other metrics cover the run up to the divergence.

Results
-------
``DIR/sweep.json``      the normalized spec, its digest (sha256 of the spec and the package version)
``DIR/chunks/``         one Parquet file per finished chunk of trials, written atomically
``DIR/trials.parquet``  one row per trial, ordered by trial: trial, seed, status, success, the
                        sampled parameters as scalar columns (e.g. ``initial.angle_deg``,
                        ``initial.axis_x``, ``plant.J_scale_x``, ``controller.gains.k_o``),
                        initial_error_deg, the metrics, message
``DIR/report.md``       success rate, success against initial angle, quantiles, worst trials, figures

Running the same command again resumes: only trials without a chunk file are computed, and the
table is the one an uninterrupted run writes. A changed spec (or package version) is refused with
the first field that differs; a change of the package's sources is only warned about. One sweep
at a time may use DIR (a lock file). Ctrl-C finishes and saves the chunks being computed (a second
Ctrl-C drops them), then exits 130; kill -9 loses at most the chunks in flight.

Execution
---------
The missing trials are cut into contiguous chunks (``--chunk-size``; default about 8 per worker, at
most 64 trials). Locally the chunks run in a pool of worker processes forked from this one after
the compiled kernels are loaded, so no worker imports or compiles anything; a worker exits when
its parent dies. With ``--scheduler`` they are Dask tasks (``compute_chunk`` depends only on its
arguments); each result carries its worker's digest of the package sources, and a mismatch is an
error. Either way this process alone writes the files. ``--trial K`` exits 1 when the trial diverged.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import shlex
import signal
import sys
import threading
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

from so3control import _files
from so3control import scenario as sc
from so3control.exceptions import InputError, check_keys, suggest
from so3control.progress import Progress

FORMAT = 1  # version of the normalized spec and of the results directory
SPEC_KEYS = ("name", "description", "scenario", "scenario_overrides", "trials", "repeats", "seed",
             "param", "grid", "success", "metrics")
SUCCESS_KEYS = ("max_final_error_deg",)
METRICS_KEYS = ("settle_threshold_deg",)
DEFAULT_MAX_FINAL_ERROR_DEG = 1.0
ATTITUDE_KEYS = ("R", "quat_wxyz", "euler_zyx_deg")
AXES = ("x", "y", "z")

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
GRID_ANGLE_KEY = "initial.angle_deg"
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
        """(column name, type) pairs: type "float64" or "string"."""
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

    # -- identity ---------------------------------------------------------------------------

    @property
    def n_trials(self) -> int:
        if self.grid:
            return math.prod(len(v) for _, v in self.grid) * self.repeats
        return self.trials

    def normalized(self) -> dict:
        """The spec with defaults filled in and the scenario inlined: itself a valid spec."""
        out = {"scenario": copy.deepcopy(self.base.raw), "seed": self.seed}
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
        from so3control import __version__

        text = json.dumps({"format": FORMAT, "version": __version__, "spec": self.normalized()},
                          sort_keys=True, allow_nan=False, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def replace(self, **changes) -> Sweep:
        """A copy with fields changed (e.g. ``trials=100``), validated again."""
        d = self.normalized()
        d["name"], d["description"] = self.name, self.description
        for k, v in changes.items():
            if k == "trials" and self.grid:
                raise InputError("this sweep has a [grid]: change `repeats`, not `trials`")
            d[k] = v
        return from_dict(d, source=f"{self.name} (changed)")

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

    # -- one trial --------------------------------------------------------------------------

    def trial_seed(self, k: int) -> int:
        """The seed of trial k's generator: SeedSequence(seed, spawn_key=(k,)), 63 bits."""
        state = np.random.SeedSequence(self.seed, spawn_key=(int(k),)).generate_state(2, np.uint32)
        return int((int(state[0]) << 32 | int(state[1])) & (2**63 - 1))

    def draw(self, k: int):
        """Trial k's sampled values: (columns, scenario overrides, attitude draw, Omega0, J scales)."""
        if not 0 <= k < self.n_trials:
            raise InputError(f"trial {k} does not exist: this sweep has trials 0 .. {self.n_trials - 1}")
        seed_k = self.trial_seed(k)
        rng = np.random.default_rng(seed_k)
        cols: dict = {"trial": int(k), "seed": seed_k}
        overrides: dict = {}
        attitude = None  # (angle [rad], axis, relative_to)
        Omega0 = None
        J_scale = None
        if self.grid:
            point, rep = divmod(k, self.repeats)
            cols["grid_point"], cols["repeat"] = point, rep
            values = _grid_point(self.grid, point)
            for (key, _), v in zip(self.grid, values):
                if key == GRID_ANGLE_KEY:
                    axis = _random_axis(rng)
                    attitude = (math.radians(v), axis, "reference")
                    cols[GRID_ANGLE_KEY] = float(v)
                    cols.update({f"initial.axis_{a}": float(x) for a, x in zip(AXES, axis)})
                else:
                    overrides[key] = cols[key] = v
        for p in self.params:
            a = p.args
            if p.key == "initial.attitude":
                if p.dist == "uniform_so3":
                    q = rng.standard_normal(4)
                    q /= np.linalg.norm(q)
                    if q[0] < 0.0:
                        q = -q
                    vn = float(np.linalg.norm(q[1:]))
                    angle = 2.0 * math.atan2(vn, q[0])
                    axis = q[1:] / vn if vn > 0.0 else np.array([1.0, 0.0, 0.0])
                else:
                    angle = math.radians(rng.uniform(a["min_deg"], a["max_deg"]))
                    axis = _random_axis(rng)
                attitude = (angle, axis, a["relative_to"])
                cols["initial.angle_deg"] = math.degrees(angle)
                cols.update({f"initial.axis_{ax}": float(x) for ax, x in zip(AXES, axis)})
            elif p.key == "initial.Omega":
                if p.dist == "normal":
                    mean = self.base.Omega0 if a["mean"] is None else np.asarray(a["mean"], float)
                    Omega0 = mean + np.asarray(a["std"], float) * rng.standard_normal(3)
                else:
                    Omega0 = rng.uniform(np.asarray(a["low"], float), np.asarray(a["high"], float), 3)
                cols.update({f"initial.Omega_{ax}": float(x) for ax, x in zip(AXES, Omega0)})
            elif p.key == "plant.J":
                J_scale = rng.uniform(a["low"], a["high"], 3)
                cols.update({f"plant.J_scale_{ax}": float(x) for ax, x in zip(AXES, J_scale)})
            else:
                n = 3 if a.get("per_axis") else None
                if p.dist == "uniform":
                    v = rng.uniform(a["low"], a["high"], n)
                elif p.dist == "loguniform":
                    v = np.exp(rng.uniform(math.log(a["low"]), math.log(a["high"]), n))
                elif p.dist == "normal":
                    v = a["mean"] + a["std"] * rng.standard_normal(n)
                elif p.dist == "random_seed":
                    v = int(rng.integers(0, 2**31 - 1))
                else:  # choice
                    v = a["values"][int(rng.integers(len(a["values"])))]
                if isinstance(v, int):
                    overrides[p.key] = cols[p.key] = v
                elif n:
                    overrides[p.key] = [float(x) for x in v]
                    cols.update({f"{p.key}_{ax}": float(x) for ax, x in zip(AXES, v)})
                else:
                    overrides[p.key] = v if isinstance(v, str) else float(v)
                    cols[p.key] = overrides[p.key]
        return cols, overrides, attitude, Omega0, J_scale

    def prepare(self, k: int):
        """Trial k as (row so far, scenario, keyword arguments of ``Scenario.run``).

        Raises InputError when the drawn values are rejected by the scenario."""
        cols, overrides, attitude, Omega0, J_scale = self.draw(k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the spec's load already showed the scenario's warnings
            scen = self.base.with_overrides(overrides) if overrides else self.base
        R_d0 = np.asarray(scen.reference.evaluate(0.0)[0], float)
        R0 = scen.R0
        if attitude is not None:
            from so3control.so3 import exp

            angle, axis, relative_to = attitude
            R_delta = exp(angle * np.asarray(axis, float))
            R0 = R_d0 @ R_delta if relative_to == "reference" else R_delta
        J = scen.J
        if J_scale is not None:
            s = np.sqrt(J_scale)
            J = s[:, None] * scen.J * s[None, :]
        from so3control.so3 import rotation_angle

        cols["initial_error_deg"] = math.degrees(rotation_angle(R_d0.T @ R0))
        kw = dict(R0=R0, J=J, settle_threshold_deg=self.settle_threshold_deg)
        if Omega0 is not None:
            kw["Omega0"] = Omega0
        return cols, scen, kw

    def run_trial(self, k: int, log_interval: float | None = None):
        """Run trial k: (row, SimulationResult or None if invalid).

        Without ``log_interval`` the log has one row at each end of the run (the sweep's way);
        the metrics do not depend on the log interval."""
        try:
            cols, scen, kw = self.prepare(k)
            n_steps = max(1, int(round(scen.duration / scen.dt)))
            if log_interval is None:
                log_interval = n_steps * scen.dt
            else:
                log_interval = scen.dt * max(1, int(round(log_interval / scen.dt)))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = scen.run(log_interval=log_interval, **kw)
        except InputError as e:  # the drawn values are not a valid run: a status, not a crash
            cols, _, _, _, _ = self.draw(k)
            row = {**cols, "status": "invalid", "success": False, "message": str(e),
                   "initial_error_deg": math.nan}
            return row, None
        lm = res.loop_metrics
        final = lm.get("final_error_deg", math.nan)
        row = dict(cols)
        row["status"] = "ok" if res.success else "diverged"
        row["success"] = bool(res.success and final < self.max_final_error_deg)
        row["message"] = res.message
        for m in metric_names(self):
            row[m] = float(lm.get(m, math.nan))
        return row, res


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


def _grid_point(grid, point: int) -> tuple:
    """Values of grid point ``point`` (first key varies slowest)."""
    sizes = [len(v) for _, v in grid]
    idx = []
    for n in reversed(sizes):
        point, i = divmod(point, n)
        idx.append(i)
    return tuple(v[i] for (_, v), i in zip(grid, reversed(idx)))


def _random_axis(rng) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


_METRIC_NAMES: list[str] = []


def metric_names(sweep: Sweep) -> list[str]:
    """Names of the simulator's per-run metrics, in its order (asked of a one-step run, once)."""
    if not _METRIC_NAMES:
        base = sweep.base
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = base.run(duration=base.dt, log_interval=base.dt)
        _METRIC_NAMES.extend(res.loop_metrics)
    return _METRIC_NAMES


# -- parsing and validation ---------------------------------------------------------------------


def _closest(word: str, options) -> str:
    """'; did you mean `key`?' for the closest dotted key (``check_keys``'s wording), else the valid ones."""
    close = difflib.get_close_matches(str(word), sorted(options), n=1, cutoff=0.5)
    return f"; did you mean `{close[0]}`?" if close else f"; valid: {', '.join(sorted(options))}"


def _check_finite(where: str, value) -> None:
    """Reject NaN and Inf anywhere in a spec value."""
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(f"{where}.{k}" if where else k, v)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(f"{where}[{i}]", v)
    elif isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"`{where}` is {value}: NaN and Inf are not allowed; give a finite number")


def _number(where: str, v, positive=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"`{where}` must be a number, got {v!r}")
    if integer and (not isinstance(v, int) and not float(v).is_integer()):
        raise InputError(f"`{where}` must be a whole number, got {v!r}")
    if positive and v <= 0:
        raise InputError(f"`{where}` must be positive, got {v!r}")
    return int(v) if integer else float(v)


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
        keys += [f"{section}.{k}" for k in sorted(allowed) if k not in skip.get(section, ())]
    keys += [f"controller.gains.{f}" for f in base.controller.GainsType.__dataclass_fields__]
    for i, d in enumerate(base.raw.get("disturbance", [])):
        keys += [f"disturbance.{i}.{k}" for k in sorted(sc.DISTURBANCE_KEYS.get(d.get("type"), ())) if k != "type"]
    ref = base.raw.get("reference", {})
    kind = ref.get("type", "constant")
    keys += [f"reference.{k}" for k in sorted(sc.REFERENCE_KEYS.get(kind, ()))
             if k not in ("type", "terms", "project", *ATTITUDE_KEYS)]
    for i, _ in enumerate(ref.get("terms", [])):
        keys += [f"reference.terms.{i}.{k}" for k in ("amplitude_deg", "frequency_hz", "phase_deg")]
    act = base.raw.get("actuators", {})
    act_keys = getattr(sc, "ACTUATOR_KEYS", {}).get(act.get("type", "ideal"), ())
    keys += [f"actuators.{k}" for k in sorted(act_keys) if k != "type"]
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
    """The scenario with the overrides applied; only its own warnings are shown (not those of the
    scenario before the overrides, e.g. of a preset that an override replaces)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = _overridden_raw(raw_scenario, overrides, base_dir)
    return sc.from_dict(raw, source=str(raw.get("name", "scenario")))


def _overridden_raw(raw_scenario, overrides: dict, base_dir: Path | None) -> dict:
    if isinstance(raw_scenario, dict):
        base = sc.from_dict(copy.deepcopy(raw_scenario), source="scenario (inline)")
    elif isinstance(raw_scenario, str):
        p = Path(raw_scenario)
        if base_dir is not None and not p.is_absolute() and (base_dir / p).exists():
            p = base_dir / p
        base = sc.load(p if p.exists() else raw_scenario)
    else:
        raise InputError(f"`scenario` must be a built-in name, a path or a table, got {raw_scenario!r}")
    raw = copy.deepcopy(base.raw)
    if isinstance(raw.get("disturbance"), dict):
        raw["disturbance"] = [raw["disturbance"]]
    # Setting one attitude form replaces the others (the scenario accepts only one).
    for section in ("initial", "reference"):
        given = [k for k in ATTITUDE_KEYS if f"{section}.{k}" in overrides]
        if given and isinstance(raw.get(section), dict):
            for k in ATTITUDE_KEYS:
                if k not in given:
                    raw[section].pop(k, None)
    base = sc.from_dict(raw, source=base.name)
    if not overrides:
        return base.raw
    for key in overrides:
        head = key.split(".")[0]
        if head not in sc.TOP_KEYS:
            raise InputError(f"unknown key `scenario_overrides.{key}`{_closest(head, sc.TOP_KEYS)}")
    try:
        return base.with_overrides(overrides).raw
    except InputError as e:
        raise InputError(f"scenario_overrides: {e}") from None
    except (IndexError, KeyError, ValueError, TypeError) as e:
        raise InputError(f"scenario_overrides: a key does not exist in scenario {base.name!r} ({e}); "
                         "index disturbances from 0, e.g. `disturbance.0.amplitude`") from None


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
        else:
            args["low"], args["high"] = _vec_or_number(f"{w}low", args["low"]), _vec_or_number(f"{w}high", args["high"])
            if np.any(np.asarray(args["low"]) > np.asarray(args["high"])):
                raise InputError(f"`{w}low` > `{w}high`; give low ≤ high")
    elif dist in ("uniform", "loguniform"):
        lo = _number(f"{w}low", args["low"], positive=dist == "loguniform")
        hi = _number(f"{w}high", args["high"], positive=dist == "loguniform")
        if lo > hi:
            raise InputError(f"`{w}low` = {lo:g} > `{w}high` = {hi:g}; give low ≤ high")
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
            vals = [float(v) for v in vals]
            if not all(0.0 <= v <= 180.0 for v in vals):
                raise InputError(f"`{where}` values must lie in [0, 180] degrees, got {values!r}")
        else:
            for v in vals:
                _try_value(base, f"`{where}`", key, v)
        out.append((key, tuple(vals)))
    return tuple(out)


def from_dict(raw: dict, source: str = "<dict>", base_dir: Path | None = None) -> Sweep:
    """Validate a parsed sweep spec (as from TOML) and build the ``Sweep``."""
    if not isinstance(raw, dict):
        raise InputError(f"{source}: a sweep spec must be a table of keys")
    _check_finite("", raw)
    check_keys("", raw, SPEC_KEYS)
    if "scenario" not in raw:
        raise InputError(f"{source}: `scenario` is required: a built-in name (e.g. \"paper\"), a path "
                         "relative to the spec file, or a table")
    overrides = raw.get("scenario_overrides", {})
    if not isinstance(overrides, dict):
        raise InputError("`scenario_overrides` must be a table ([scenario_overrides])")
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
    name = str(raw.get("name", Path(source).stem if source.endswith(".toml") else source))
    return Sweep(base=base, params=params, grid=grid, trials=trials, repeats=repeats, seed=seed,
                 max_final_error_deg=thr, settle_threshold_deg=settle, name=name,
                 description=str(raw.get("description", "")))


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> Sweep:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source} is not valid TOML: {e}") from None
    return from_dict(raw, source, base_dir)


def builtin_names() -> list[str]:
    """Names of the sweep specs shipped with the package."""
    return _files.builtin_names("so3control.sweeps")


def load(path_or_name) -> Sweep:
    """A sweep spec from a TOML file, or a built-in one by name."""
    text, source, folder = _files.read(path_or_name, "so3control.sweeps", "sweep")
    return loads(text, source=source, base_dir=folder)


# -- computing chunks (runs in worker processes) --------------------------------------------------

_WORKER_SWEEPS: dict[str, Sweep] = {}


def _worker_sweep(normalized: dict, digest: str) -> Sweep:
    sw = _WORKER_SWEEPS.get(digest)
    if sw is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sw = from_dict(normalized, source="sweep")
        if sw.digest != digest:
            from so3control import __version__

            raise InputError(f"this worker's so3control ({__version__}) gives the spec another digest; "
                             "install the same so3control version on every worker")
        _WORKER_SWEEPS.clear()
        _WORKER_SWEEPS[digest] = sw
    return sw


def compute_chunk(normalized: dict, digest: str, start: int, stop: int) -> dict:
    """Run trials start .. stop-1 and return their rows as plain columns (no pyarrow in workers).

    This is the unit of work of both the local pool and Dask; it depends only on its arguments."""
    from so3control._jit import _SOURCE_HASH

    sw = _worker_sweep(normalized, digest)
    names = [n for n, _ in sw.schema()]
    columns: dict[str, list] = {n: [] for n in names}
    steps = 0
    t0 = time.perf_counter()
    for k in range(start, stop):
        row, res = sw.run_trial(k)
        for n in names:
            columns[n].append(row.get(n, math.nan if n not in ("message", "status") else ""))
        if res is not None:
            steps += int(res.info.get("steps", 0))
    return {"start": start, "stop": stop, "columns": columns, "steps": steps,
            "seconds": time.perf_counter() - t0, "source_hash": _SOURCE_HASH.hex(), "pid": os.getpid()}


def _worker_init() -> None:
    """Local pool workers: leave Ctrl-C to the parent, and exit when the parent is gone (kill -9):
    a thread polls the parent's pid (the compiled loop holds the GIL, so it runs between trials)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


# -- the results directory ----------------------------------------------------------------------

CHUNK_RE = re.compile(r"^trials-(\d+)-(\d+)\.parquet$")


class _Uninterrupted:
    """Hold back Ctrl-C (SIGINT) while a file is written, so that an interrupt never leaves half a
    chunk behind; the KeyboardInterrupt is raised as soon as the write is done."""

    def __enter__(self):
        self.masked = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
        if self.masked:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        return self

    def __exit__(self, *exc):
        if self.masked:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        return False


def _atomic_write(path: Path, write) -> None:
    """write(file) into a temporary file beside ``path``, flushed to disk, then renamed over it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with _Uninterrupted():
        try:
            with open(tmp, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    _atomic_write(path, lambda f: f.write(data))


def _atomic_write_table(path: Path, table) -> None:
    import pyarrow.parquet as pq

    _atomic_write(path, lambda f: pq.write_table(table, f))


def _first_difference(a, b, where="spec") -> str | None:
    if type(a) is not type(b):
        return where
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}.{k}"
            d = _first_difference(a[k], b[k], f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{where} (length {len(a)} vs {len(b)})"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if a == b else where


class ResultsDir:
    """DIR of one sweep: the manifest, the chunk files and the assembled table."""

    def __init__(self, out, sweep: Sweep):
        self.out = Path(out)
        self.sweep = sweep
        self.chunks = self.out / "chunks"
        self.manifest_path = self.out / "sweep.json"
        self._lock = None

    def open(self, spec_arg: str) -> None:
        """Create or check DIR (refusing another spec's results) and lock it for this process."""
        from so3control import __version__
        from so3control._jit import _SOURCE_HASH

        if self.out.exists() and not self.out.is_dir():
            raise InputError(f"--out {str(self.out)!r} is a file; give a directory")
        if self.out.is_dir() and any(self.out.iterdir()) and not self.manifest_path.exists():
            raise InputError(f"--out {str(self.out)!r} exists and is not a sweep directory (no sweep.json); "
                             "give a new or empty directory")
        self.out.mkdir(parents=True, exist_ok=True)
        self._acquire_lock()
        digest = self.sweep.digest
        if self.manifest_path.exists():
            try:
                old = json.loads(self.manifest_path.read_text())
            except (OSError, ValueError) as e:
                raise InputError(f"{self.manifest_path} is unreadable ({e}); use a new --out directory") from None
            if old.get("digest") != digest:
                what = []
                if old.get("version") != __version__:
                    what.append(f"it was made by so3control {old.get('version')}, this is {__version__}")
                diff = _first_difference(old.get("spec"), self.sweep.normalized())
                if diff:
                    what.append(f"the spec differs at `{diff}`")
                raise InputError(
                    f"{self.out} holds the results of a different sweep ({'; '.join(what) or 'digest differs'}); "
                    f"refusing to mix them: use a new --out directory, or delete {self.out} to start over")
            if old.get("source_hash") != _SOURCE_HASH.hex():
                from so3control.exceptions import warn

                warn(f"the package's source changed since this sweep started in {self.out}; "
                     "the remaining trials run the current code")
        else:
            manifest = {"format": FORMAT, "digest": digest, "version": __version__,
                        "source_hash": _SOURCE_HASH.hex(), "name": self.sweep.name, "spec_arg": spec_arg,
                        "n_trials": self.sweep.n_trials, "spec": self.sweep.normalized()}
            _atomic_write_bytes(self.manifest_path, (json.dumps(manifest, indent=1) + "\n").encode())
        self.chunks.mkdir(exist_ok=True)
        for p in list(self.chunks.glob(".*.part")) + list(self.out.glob(".*.part")):
            p.unlink(missing_ok=True)  # left by a killed run; we hold the lock

    def _acquire_lock(self) -> None:
        import fcntl

        f = open(self.out / ".lock", "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            raise InputError(f"{self.out} is in use by another running sweep; wait for it or use another --out") \
                from None
        self._lock = f

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def done_ranges(self) -> list[tuple[int, int]]:
        out = []
        for p in self.chunks.iterdir():
            m = CHUNK_RE.match(p.name)
            if m:
                out.append((int(m.group(1)), int(m.group(2))))
        return sorted(out)

    def missing(self) -> list[int]:
        """Trial indices without a chunk file."""
        have = np.zeros(self.sweep.n_trials, dtype=bool)
        for a, b in self.done_ranges():
            have[a:min(b, len(have))] = True
        return np.flatnonzero(~have).tolist()

    def write_chunk(self, result: dict) -> None:
        table = self.to_table(result["columns"])
        _atomic_write_table(self.chunks / f"trials-{result['start']:07d}-{result['stop']:07d}.parquet", table)

    def to_table(self, columns: dict):
        import pyarrow as pa

        types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string(), "bool": pa.bool_()}
        schema = pa.schema([(n, types[t]) for n, t in self.sweep.schema()])
        return pa.table({n: pa.array(columns[n], type=schema.field(n).type) for n in schema.names}, schema=schema)

    def assemble(self):
        """All chunk files as one table ordered by trial; written to trials.parquet atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [pq.read_table(self.chunks / f"trials-{a:07d}-{b:07d}.parquet") for a, b in self.done_ranges()]
        table = pa.concat_tables(tables).sort_by("trial")
        trial = table.column("trial").to_numpy()
        if not np.array_equal(trial, np.arange(self.sweep.n_trials)):
            raise RuntimeError(f"{self.chunks} does not hold every trial exactly once "
                               f"({len(trial)} rows for {self.sweep.n_trials} trials)")
        table = table.replace_schema_metadata({"so3control.sweep_digest": self.sweep.digest})
        _atomic_write_table(self.out / "trials.parquet", table)
        return table


def plan_chunks(missing: list[int], chunk_size: int) -> list[tuple[int, int]]:
    """Contiguous runs of the missing trials, cut into pieces of at most chunk_size."""
    pieces = []
    i = 0
    while i < len(missing):
        j = i
        while j + 1 < len(missing) and missing[j + 1] == missing[j] + 1 and j + 1 - i < chunk_size:
            j += 1
        pieces.append((missing[i], missing[j] + 1))
        i = j + 1
    return pieces


def default_chunk_size(n_missing: int, workers: int) -> int:
    """About 8 chunks per worker, at most 64 trials each: little lost on a kill, little overhead."""
    return max(1, min(64, math.ceil(n_missing / (8 * max(1, workers)))))


# -- progress -----------------------------------------------------------------------------------


# -- running ------------------------------------------------------------------------------------


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _run_serial(sweep: Sweep, pieces, on_done) -> None:
    normalized, digest = sweep.normalized(), sweep.digest
    _WORKER_SWEEPS[digest] = sweep
    for a, b in pieces:
        on_done(compute_chunk(normalized, digest, a, b))


def _run_pool(sweep: Sweep, pieces, workers: int, on_done, stream) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    normalized, digest = sweep.normalized(), sweep.digest
    # fork: the workers inherit the compiled kernels and the parsed spec instead of importing and
    # loading them again (measured on 2 cores: pool start to first result 0.04 s with fork, 1.0 s
    # with spawn or forkserver and the kernels on disk; a cold cache costs ~14 s to compile).
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    _WORKER_SWEEPS[digest] = sweep
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                             initializer=_worker_init)
    pending = set()
    try:
        pending = {ex.submit(compute_chunk, normalized, digest, a, b) for a, b in pieces}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                on_done(f.result())
    except KeyboardInterrupt:
        for f in pending:
            f.cancel()
        running = [f for f in pending if not f.cancelled()]
        if running:
            print(f"\nstopping: saving the {len(running)} chunk(s) being computed (Ctrl-C again to drop them)",
                  file=stream, flush=True)
            try:
                for f in running:
                    try:
                        on_done(f.result())
                    except Exception:  # noqa: BLE001 - a broken chunk is simply not saved
                        pass
            except KeyboardInterrupt:
                pass
        _terminate(ex)
        raise
    except BaseException:
        _terminate(ex)
        raise
    ex.shutdown(wait=True)


def _terminate(ex) -> None:
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=2.0)


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'so3control[cluster]'") from None
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} ({e}); start one "
                         "(`dask scheduler`, then `dask worker ADDRESS`) or drop --scheduler to run here") from None


def _dask_threads(client) -> int:
    return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))


def _run_dask(sweep: Sweep, pieces, client, on_done) -> None:
    from dask.distributed import as_completed

    normalized, digest = sweep.normalized(), sweep.digest
    futures = []
    try:
        spec = client.scatter(normalized, broadcast=True)
        futures = [client.submit(compute_chunk, spec, digest, a, b, pure=False) for a, b in pieces]
        for f in as_completed(futures):
            on_done(f.result())
    except BaseException:
        client.cancel(futures)
        raise


def run(sweep: Sweep, out, *, workers: int | None = None, scheduler: str | None = None,
        chunk_size: int | None = None, spec_arg: str | None = None, report: bool = True,
        plots: bool = True, stream=None) -> dict:
    """Run (or resume) the sweep into ``out``; returns a summary dict.

    workers: local processes (default all cores; 1 runs in this process). scheduler: a Dask
    scheduler address (then ``workers`` is ignored). Raises KeyboardInterrupt after saving the
    finished chunks when interrupted."""
    from so3control._jit import _SOURCE_HASH

    stream = sys.stderr if stream is None else stream
    spec_arg = spec_arg or sweep.name
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {workers}")
    rd = ResultsDir(out, sweep)
    rd.open(spec_arg)
    client = None
    try:
        missing = rd.missing()
        if scheduler and missing:
            client = _dask_client(scheduler)
            n_workers = _dask_threads(client)
        else:
            n_workers = workers or _cpu_count()
        size = chunk_size or default_chunk_size(len(missing), n_workers)
        pieces = plan_chunks(missing, size)
        where = f"Dask at {scheduler}" if scheduler else f"{n_workers} local worker(s)"
        if missing:
            print(f"sweep {sweep.name}: {sweep.n_trials:,} trials, {len(missing):,} to compute "
                  f"in {len(pieces)} chunks on {where}", file=stream, flush=True)
            metric_names(sweep)  # compiles (or loads) the kernels here, once, before any fork
        progress = Progress(sweep.n_trials, sweep.n_trials - len(missing), stream) if missing else None
        stats = {"steps": 0, "computed": 0}
        own_hash = _SOURCE_HASH.hex()

        def on_done(result):
            if result["source_hash"] != own_hash:
                raise InputError("a worker runs other so3control sources than this machine; install the "
                                 "same version everywhere (its digest of the sources differs)")
            rd.write_chunk(result)
            n = result["stop"] - result["start"]
            stats["steps"] += result["steps"]
            stats["computed"] += n
            progress.advance(n, result["steps"])

        t0 = time.perf_counter()
        try:
            if not pieces:
                pass
            elif client is not None:
                _run_dask(sweep, pieces, client, on_done)
            elif n_workers == 1 or len(pieces) == 1:
                _run_serial(sweep, pieces, on_done)
            else:
                _run_pool(sweep, pieces, min(n_workers, len(pieces)), on_done, stream)
        except KeyboardInterrupt:
            if progress:
                progress.close()
            saved = sweep.n_trials - len(rd.missing())
            print(f"interrupted: {saved:,} of {sweep.n_trials:,} trials are saved in {rd.out}; "
                  "run the same command to resume", file=stream, flush=True)
            raise
        seconds = time.perf_counter() - t0
        if progress:
            progress.close()
        table = rd.assemble()
        success = np.asarray(table.column("success").to_numpy(zero_copy_only=False), bool)
        summary = {"out": str(rd.out), "n_trials": sweep.n_trials, "computed": stats["computed"],
                   "seconds": seconds, "steps": stats["steps"],
                   "steps_per_s": stats["steps"] / seconds if seconds > 0 and stats["steps"] else math.nan,
                   "workers": n_workers, "success_rate": float(success.mean()),
                   "table": str(rd.out / "trials.parquet")}
        if report:
            from so3control.sweep_report import write_report

            summary["report"] = str(write_report(table, sweep, rd.out, spec_arg, plots=plots))
        return summary
    finally:
        if client is not None:
            client.close()
        rd.close()


def run_single(sweep: Sweep, k: int, out, plots: bool = True) -> tuple[dict, object]:
    """Rerun trial k alone with a full log: timeseries.csv, metrics.json, trial.parquet (the row)."""
    out = Path(out)
    row, res = sweep.run_trial(k, log_interval=sweep.base.log_interval)
    out.mkdir(parents=True, exist_ok=True)
    rd = ResultsDir(out, sweep)
    _atomic_write_table(out / "trial.parquet", rd.to_table({n: [row.get(n)] for n, _ in sweep.schema()}))
    if res is not None:
        res.to_csv(out / "timeseries.csv")
        meta = {"trial": row, "run": res.summary()}
        if plots:
            from so3control.plotting import paper_figures

            paper_figures(res, out, title=f"{sweep.name}, trial {k}")
    else:
        meta = {"trial": row}
    from so3control.results import _jsonable

    _atomic_write_bytes(out / "metrics.json", (json.dumps(_jsonable(meta), indent=2) + "\n").encode())
    return row, res


def command(spec: str, *, out: str, trial: int | None = None, workers: int | None = None,
            scheduler: str | None = None, chunk_size: int | None = None, plots: bool = True) -> int:
    """The ``so3control sweep`` command (the CLI's handler calls this)."""
    sweep = load(spec)
    if chunk_size is not None and chunk_size < 1:
        raise InputError(f"--chunk-size must be ≥ 1, got {chunk_size}")
    if trial is not None:
        row, res = run_single(sweep, trial, out, plots=plots)
        print(f"trial {trial} (seed {row['seed']}): {row['status']}, "
              f"{'success' if row['success'] else 'failure'}; final error {row.get('final_error_deg', math.nan):.3g}°, "
              f"settling time {row.get('settling_time', math.nan):.3g} s; {row['message']}")
        print(f"wrote {out}/: trial.parquet, metrics.json" + (", timeseries.csv" if res is not None else ""))
        return 1 if row["status"] == "diverged" else 0  # as `so3control run` does
    s = run(sweep, out, workers=workers, scheduler=scheduler, chunk_size=chunk_size, spec_arg=spec, plots=plots)
    rate = f"; {s['steps_per_s']:,.0f} trial-steps/s on {s['workers']} worker(s)" if s["computed"] else ""
    print(f"{s['n_trials']:,} trials ({s['computed']:,} computed now, {s['seconds']:.1f} s{rate}); "
          f"success rate {100 * s['success_rate']:.2f} %")
    print(f"wrote {s['table']}" + (f", {s['report']}" if "report" in s else ""))
    return 0


def rerun_command(spec_arg: str, k: int, out) -> str:
    """The shell command that reruns trial k of a sweep."""
    dest = shlex.quote(str(Path(out) / f"trial-{k}"))
    return f"so3control sweep {shlex.quote(str(spec_arg))} --trial {k} --out {dest}"


__all__ = ["Param", "ResultsDir", "Sweep", "builtin_names", "command", "compute_chunk", "from_dict", "load",
           "loads", "plan_chunks", "run", "run_single"]
