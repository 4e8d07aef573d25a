"""Tuning: gains for the user's vehicle and flight, found, validated and compared fairly.

    so3control tune SPEC --out DIR [--trials N] [--workers N] [--scheduler ADDR]

A spec (TOML, or the name of a built-in one in ``so3control/tunes/``) names a controller and its
free gains with bounds the theory allows, one or more scenarios (or a comparison suite) with a
sweep's robustness draws and a number of samples per candidate (the same samples for every
candidate), one objective (or several, for a Pareto front) aggregated over the samples, and
constraints. Optuna proposes candidates in fixed batches; they run in parallel on the sweep's
executors and compiled loop; the study lives in DIR/study.db and resumes after any kill. The
format is described in full in ``docs/tune-spec.md``.

One module per concern, each importing only those before it:

    space       ``Space``, ``FreeGain``: the free gains, their bounds checked against the theory
    objective   metrics, statistics over samples, objectives and constraints
    spec        ``Tune``: parsing and validation of a spec, its cases (one sweep per scenario), digest
    evaluate    one run, a piece of a batch (the executors' unit of work), a candidate's score
    study       ``TuneDir``: the manifest, the lock, the Optuna studies; the per-trial seeded sampler
    runner      ``run`` (ask, evaluate, tell; resumable)
    outputs     trials.parquet, best.toml, pareto.toml, the validation on fresh samples, the claims
    report      report.md and its figures
    tuned       ``apply_tuned``: a suite's controllers with the gains of a tuning directory
"""

from so3control.apps.tune.objective import ALL_METRICS, STATISTICS, aggregate
from so3control.apps.tune.runner import require_optuna, run
from so3control.apps.tune.space import FreeGain, Space, parse_space
from so3control.apps.tune.spec import Tune, builtin_names, from_dict, load, loads
from so3control.apps.tune.tuned import apply_tuned, read_tuned

__all__ = [
    "ALL_METRICS", "FreeGain", "STATISTICS", "Space", "Tune", "aggregate", "apply_tuned", "builtin_names",
    "from_dict", "load", "loads", "parse_space", "read_tuned", "require_optuna", "run",
]  # fmt: skip
