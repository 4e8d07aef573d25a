"""Running candidates: one (candidate, scenario, sample) run, a piece of a batch (the unit of work
of every executor), and the aggregation of a candidate's runs into its score.

A batch of candidates is flattened into items ``(candidate j, case c, sample k)``, candidate
major; the executors of ``so3control.apps.executors`` run contiguous pieces of it anywhere (this
process, forked workers, Dask) and ``compute_piece`` depends only on its arguments, so a
candidate's runs are the same whichever worker runs them.
"""

from __future__ import annotations

import math
import os
import warnings

from so3control.apps.tune.objective import ALL_METRICS, LOG_METRICS, aggregate, log_metrics
from so3control.apps.tune.spec import Tune, digest_of, from_normalized
from so3control.exceptions import InputError
from so3control.loop.simulator import METRIC_NAMES

AGG_STATS = ("mean", "max")  # every metric's aggregates kept in the table, besides the objectives'
LOG_INTERVAL = 0.01  # [s] of the decimated log the log metrics are computed from

# -- one run ------------------------------------------------------------------------------------

_PREPARED: dict = {}  # (digest, study, case, k) -> (scenario, run keywords) or the InputError's text


def _prepared(tune: Tune, digest: str, s: int, c: int, k: int):
    key = (digest, s, c, k)
    hit = _PREPARED.get(key)
    if hit is None:
        try:
            _, scen, kw = tune.studies[s].cases[c].sweep.prepare(k)
            hit = (scen, kw)
        except InputError as e:
            hit = str(e)
        if len(_PREPARED) > 4096:
            _PREPARED.clear()
        _PREPARED[key] = hit
    return hit


def run_sample(tune: Tune, digest: str, s: int, c: int, k: int, gains: dict) -> dict:
    """Metrics of candidate ``gains`` (the free gains) on sample k of case c of study s, with
    ``status`` ("ok", "diverged", "invalid") and ``message``."""
    row = {m: math.nan for m in ALL_METRICS}
    hit = _prepared(tune, digest, s, c, k)
    if isinstance(hit, str):
        return {**row, "status": "invalid", "message": hit}
    scen, kw = hit
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scen = scen.with_overrides({f"controller.gains.{g}": v for g, v in gains.items()})
            n_steps = max(1, int(round(scen.duration / scen.dt)))
            # the log metrics need a log, not a fine one: 100 Hz resolves the estimate's error
            log_interval = scen.dt * max(1, round(LOG_INTERVAL / scen.dt)) if tune.needs_log else n_steps * scen.dt
            res = scen.run(log_interval=log_interval, **kw)
    except InputError as e:
        return {**row, "status": "invalid", "message": str(e)}
    lm = res.loop_metrics
    for m in METRIC_NAMES + scen.metric_names:  # the package's and the scenario's own ([[metric]])
        row[m] = float(lm.get(m, math.nan))
    if tune.needs_log:
        row.update(log_metrics(res, scen))
    row["status"] = "ok" if res.success else "diverged"
    row["message"] = res.message
    return row


# -- pieces of a batch (run in workers) -----------------------------------------------------------

_SPECS: dict[str, Tune] = {}


def worker_spec(normalized: dict, digest: str) -> Tune:
    tune = _SPECS.get(digest)
    if tune is None:
        if digest_of(normalized) != digest:
            from so3control._version import __version__

            raise InputError(f"this worker's so3control ({__version__}) gives the tuning spec another digest; "
                             "install the same so3control version on every worker")
        tune = from_normalized(normalized)
        _SPECS.clear()
        _SPECS[digest] = tune
    return tune


def items(tune: Tune, s: int, n_candidates: int, first_sample: int, n_samples: int) -> list[tuple[int, int, int]]:
    """(candidate, case, sample) of every run of a batch, candidate major."""
    cases = range(len(tune.studies[s].cases))
    return [(j, c, first_sample + k) for j in range(n_candidates) for c in cases for k in range(n_samples)]


def compute_piece(normalized: dict, digest: str, s: int, candidates: list, first_sample: int, n_samples: int,
                  start: int, stop: int) -> dict:
    """Runs start .. stop-1 of the batch ``candidates`` (free gains) of study s on samples
    first_sample .. first_sample + n_samples - 1 of each case. Depends only on its arguments."""
    from so3control._jit import _SOURCE_HASH

    tune = worker_spec(normalized, digest)
    todo = items(tune, s, len(candidates), first_sample, n_samples)[start:stop]
    rows = [run_sample(tune, digest, s, c, k, candidates[j]) for j, c, k in todo]
    return {"start": start, "stop": stop, "rows": rows, "source_hash": _SOURCE_HASH.hex(), "pid": os.getpid()}


def preload(tune: Tune) -> None:
    """Compile (or load) the loop of every case here, before any fork, so that no worker compiles:
    one step of each case's base scenario."""
    for st in tune.studies:
        for case in st.cases:
            base = case.sweep.base
            steps = base.settings.sample_every if base.settings.sampled else 1
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                base.run(duration=base.dt * steps, log_interval=base.dt * steps)


# -- a candidate's score --------------------------------------------------------------------------


def score(tune: Tune, runs: list[dict]) -> dict:
    """A candidate's score from its runs (every case and sample): its objective values, its
    aggregated metrics, its constraint violations and its status ("ok", "infeasible", "diverged",
    "invalid") with a message."""
    n = len(runs)
    status = [r["status"] for r in runs]
    agg = {}
    own = [k for k in runs[0] if k not in ALL_METRICS and k not in ("status", "message")]  # [[metric]]
    for m in tuple(ALL_METRICS) + tuple(own):
        vals = [r.get(m, math.nan) for r in runs]
        if m in LOG_METRICS and not tune.needs_log:
            continue
        for st in AGG_STATS:
            agg[f"{st}({m})"] = aggregate(vals, st)
    values = []
    for o in tune.objectives:
        v = aggregate([r.get(o.metric, math.nan) for r in runs], o.statistic)
        agg[o.label] = v
        values.append(v)
    violations = {}
    for c in tune.constraints:
        v = aggregate([r.get(c.metric, math.nan) for r in runs], c.statistic)
        agg[c.label] = v
        violations[c.label] = c.violation(v)
    out = {"values": values, "metrics": agg, "violations": violations, "n_runs": n,
           "n_diverged": status.count("diverged"), "n_invalid": status.count("invalid")}
    if "invalid" in status:
        first = next(r for r in runs if r["status"] == "invalid")
        out.update(status="invalid", message=f"{status.count('invalid')} of {n} runs invalid: {first['message']}")
    elif "diverged" in status and tune.no_divergence:
        first = next(r for r in runs if r["status"] == "diverged")
        out.update(status="diverged", message=f"{status.count('diverged')} of {n} runs {first['message']}")
    elif any(v > 0 for v in violations.values()):
        broken = [k for k, v in violations.items() if v > 0]
        out.update(status="infeasible", message="violates " + "; ".join(broken))
    elif not all(math.isfinite(v) for v in values):
        undefined = [o.label for o, v in zip(tune.objectives, values) if not math.isfinite(v)]
        out.update(status="infeasible", message=f"{', '.join(undefined)} undefined on some run (e.g. never settled)")
    else:
        out.update(status="ok", message="")
    return out
