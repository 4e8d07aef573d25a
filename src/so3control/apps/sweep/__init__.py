"""Monte Carlo and grid sweeps of a scenario: many trials on every core, resumable, or on a cluster.

    so3control sweep SPEC --out DIR                  run (or resume) the sweep; DIR/trials.parquet, DIR/report.md
    so3control sweep SPEC --trial K --out DIR2      rerun trial K alone with its full log
    so3control sweep SPEC --out DIR --workers N     N local worker processes (default: all cores)
    so3control sweep SPEC --out DIR --scheduler tcp://host:8786    run the chunks on a Dask cluster

A spec (TOML, or the name of a built-in one in ``so3control/sweeps/``) names a scenario, a number
of trials or a grid, a root seed and ``[[param]]`` distributions; trial k depends only on (spec,
k). The spec format, the seeds, the results directory and the execution are described in full in
``docs/sweep-spec.md``.

One module per concern, each importing only those before it:

    sampling    trial k's seed, drawn values and scenario
    spec        ``Sweep``, ``Param``: parsing and validation of a spec, its digest, its table's columns
    storage     ``ResultsDir``: the manifest, the lock, atomic chunk files, the assembled table
    (so3control.apps.executors: where chunks run, this process, a pool of forked processes, Dask)
    report      ``report.md`` and its figures, from the table alone
    runner      ``run`` (resumable), ``run_single`` (``--trial K``), ``compute_chunk``
"""

from so3control.apps.executors import ClusterError, cpu_count
from so3control.apps.sweep.report import rerun_command, write_report
from so3control.apps.sweep.runner import (
    TrialRun,
    compute_chunk,
    default_chunk_size,
    load_kernels,
    plan_chunks,
    run,
    run_single,
    run_trial,
)
from so3control.apps.sweep.spec import Param, Sweep, builtin_names, from_dict, load, loads, metric_names
from so3control.apps.sweep.storage import ResultsDir

__all__ = [
    "ClusterError", "Param", "ResultsDir", "Sweep", "TrialRun", "builtin_names", "compute_chunk",
    "cpu_count", "default_chunk_size", "from_dict", "load", "load_kernels", "loads", "metric_names",
    "plan_chunks", "rerun_command", "run", "run_single", "run_trial", "write_report",
]  # fmt: skip
