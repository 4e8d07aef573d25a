"""What a candidate is scored by: metrics per sample, aggregated over the samples by a statistic,
and the constraints it must meet.

Metrics are any of the package's run metrics (``metrics.REGISTRY``): the simulator's, accumulated
every step (``simulator.METRIC_NAMES``), and those of a decimated log (``metrics.LOG``: the
estimate's error ``dhat_error_rms``, ``dhat_error_rms_settled``, ``dhat_error_ratio`` (claim 4's
measure), ``rotor_saturation_fraction``, ...), for which a 100 Hz log is kept only when a spec asks
for one of them.

Statistics over the samples (``STATISTICS``): mean, median, max, min, std, and quantiles written
``q90`` (the 0.90 quantile) or ``q99.5``. A sample on which a metric is undefined (NaN: a run that
never settled, a diverged one) makes every statistic of it undefined: the candidate is infeasible.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from so3control._text import suggest
from so3control.exceptions import InputError
from so3control.loop import metrics as M
from so3control.loop.simulator import METRIC_NAMES
from so3control.validate import check_keys, tables

LOG_METRICS = M.names(M.LOG)
ALL_METRICS = tuple(METRIC_NAMES) + LOG_METRICS
STATISTICS = ("mean", "median", "max", "min", "std", "qNN")
_Q = re.compile(r"^q(\d+(\.\d+)?)$")
DIRECTIONS = ("minimize", "maximize")
OBJECTIVE_KEYS = ("metric", "statistic", "direction")
CONSTRAINT_KEYS = ("metric", "statistic", "max", "min")
CONSTRAINTS_KEYS = ("no_divergence", "max_peak_torque", "max_settling_time", "no_rotor_saturation")


def check_statistic(where: str, name) -> str:
    if not isinstance(name, str):
        raise InputError(f"`{where}` must be a statistic name ({', '.join(STATISTICS)}), got {name!r}")
    m = _Q.match(name)
    if m:
        if not 0.0 <= float(m.group(1)) <= 100.0:
            raise InputError(f"`{where}` = {name!r}: a quantile qNN needs 0 ≤ NN ≤ 100 (e.g. q90)")
        return name
    if name not in STATISTICS[:-1]:
        raise InputError(f"`{where}` = {name!r} is not a statistic" + suggest(name, STATISTICS[:-1] + ("q90",)))
    return name


def check_metric(where: str, name, own=()) -> str:
    """A metric's name: one of the package's (``ALL_METRICS``) or of the scenarios' own in-loop
    metrics ``own`` (``[[metric]]``, present in every scenario of the tuning)."""
    if not isinstance(name, str) or (name not in ALL_METRICS and name not in own):
        raise InputError(f"`{where}` = {name!r} is not a metric" + suggest(name, tuple(ALL_METRICS) + tuple(own))
                         + ("" if not own else f" (the scenarios' own: {', '.join(own)})"))
    return name


def aggregate(values, statistic: str) -> float:
    """The statistic of a metric's values over the samples; NaN when any value is NaN."""
    x = np.asarray(values, float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        return math.nan
    m = _Q.match(statistic)
    if m:
        return float(np.quantile(x, float(m.group(1)) / 100.0))
    return float({"mean": np.mean, "median": np.median, "max": np.max, "min": np.min, "std": np.std}[statistic](x))


@dataclasses.dataclass(frozen=True)
class Objective:
    metric: str
    statistic: str = "mean"
    direction: str = "minimize"

    @property
    def label(self) -> str:
        return f"{self.statistic}({self.metric})"


@dataclasses.dataclass(frozen=True)
class Constraint:
    """statistic(metric) ≤ upper (or ≥ lower)."""

    metric: str
    statistic: str
    upper: float = math.inf
    lower: float = -math.inf
    name: str = ""

    @property
    def label(self) -> str:
        bound = f"≤ {self.upper:g}" if math.isfinite(self.upper) else f"≥ {self.lower:g}"
        return self.name or f"{self.statistic}({self.metric}) {bound}"

    def violation(self, value: float) -> float:
        """0 when met, else how far it is violated (inf when undefined)."""
        if not math.isfinite(value):
            return math.inf
        return max(0.0, value - self.upper, self.lower - value)


def parse_objectives(raw, own=()) -> tuple[Objective, ...]:
    if raw is None:
        raise InputError("the spec needs an [[objective]] (metric = ..., statistic = \"mean\")")
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise InputError("`objective` must be a table or a list of tables ([[objective]])")
    out = []
    for i, o in enumerate(raw):
        w = f"objective[{i}]"
        check_keys(f"{w}.", o, OBJECTIVE_KEYS)
        if "metric" not in o:
            raise InputError(f"`{w}` needs `metric` (e.g. \"rms_error_deg\")")
        d = o.get("direction", "minimize")
        if d not in DIRECTIONS:
            raise InputError(f"`{w}.direction` = {d!r}" + suggest(d, DIRECTIONS))
        out.append(Objective(check_metric(f"{w}.metric", o["metric"], own),
                             check_statistic(f"{w}.statistic", o.get("statistic", "mean")), d))
    labels = [o.label for o in out]
    if len(set(labels)) != len(labels):
        raise InputError(f"objectives repeat: {labels}; give each once")
    return tuple(out)


def parse_constraints(named: dict, general, own=()) -> tuple[bool, tuple[Constraint, ...]]:
    """(no_divergence, constraints) from ``[constraints]`` and ``[[constraint]]``."""
    check_keys("constraints.", named, CONSTRAINTS_KEYS)
    no_div = named.get("no_divergence", True)
    if not isinstance(no_div, bool):
        raise InputError(f"`constraints.no_divergence` must be true or false, got {no_div!r}")
    out = []

    def bound(where, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(f"`{where}` must be a positive number, got {v!r}")
        return float(v)

    if "max_peak_torque" in named:
        out.append(Constraint("max_abs_tau", "max", bound("constraints.max_peak_torque", named["max_peak_torque"]),
                              name=f"peak torque ≤ {named['max_peak_torque']:g} N·m on every sample"))
    if "max_settling_time" in named:
        out.append(Constraint("settling_time", "max",
                              bound("constraints.max_settling_time", named["max_settling_time"]),
                              name=f"settling time ≤ {named['max_settling_time']:g} s on every sample"))
    sat = named.get("no_rotor_saturation", False)
    if not isinstance(sat, bool):
        raise InputError(f"`constraints.no_rotor_saturation` must be true or false, got {sat!r}")
    if sat:
        out.append(Constraint("rotor_saturation_fraction", "max", 0.0, name="no rotor saturation on any sample"))
    general = tables("constraint", [] if general is None else general,
                     '[[constraint]] metric = "peak_error_after_onset_deg", max = 0.3')
    for i, c in enumerate(general):
        w = f"constraint[{i}]"
        check_keys(f"{w}.", c, CONSTRAINT_KEYS)
        if "metric" not in c or ("max" in c) == ("min" in c):
            raise InputError(f"`{w}` needs `metric` and one of `max`, `min`")
        metric = check_metric(f"{w}.metric", c["metric"], own)
        stat = check_statistic(f"{w}.statistic", c.get("statistic", "max"))
        v = c.get("max", c.get("min"))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"`{w}` bound must be a finite number, got {v!r}")
        out.append(Constraint(metric, stat, upper=float(v)) if "max" in c else Constraint(metric, stat, lower=float(v)))
    return no_div, tuple(out)


# -- metrics from a decimated log ---------------------------------------------------------------


def log_metrics(res, scen) -> dict[str, float]:
    """``LOG_METRICS`` of one run with a log (``metrics.log_metrics``, its scenario's actuator)."""
    out = dict.fromkeys(LOG_METRICS, math.nan)
    out.update(M.log_metrics(res, scen.actuator))
    return out
