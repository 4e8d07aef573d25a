"""Running a sweep: one trial, one chunk of trials, the whole sweep (resumable), the CLI command.

``run`` opens the results directory (``storage``), plans the missing trials as chunks, hands them
to an executor (``executors``: this process, a fork pool, Dask), writes each chunk as it arrives,
assembles the table and writes the report (``report``). ``compute_chunk`` is the unit of work of
every executor and depends only on its arguments.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from so3control._files import FolderLock, clear_temporaries, refuse_links
from so3control.apps import executors
from so3control.apps.progress import Progress
from so3control.apps.sweep.report import write_report
from so3control.apps.sweep.spec import Sweep, from_dict, metric_names
from so3control.apps.sweep.storage import ResultsDir, atomic_write_bytes, atomic_write_table
from so3control.exceptions import InputError


class TrialRun(NamedTuple):
    """One trial: its row of the table, its SimulationResult and its scenario (both None when the
    drawn values were rejected)."""

    row: dict
    result: object
    scenario: object


def run_trial(sweep: Sweep, k: int, log_interval: float | None = None) -> TrialRun:
    """Run trial k.

    Without ``log_interval`` the log has one row at each end of the run (the sweep's way);
    the metrics do not depend on the log interval."""
    try:
        cols, scen, kw = sweep.prepare(k)
        n_steps = max(1, int(round(scen.duration / scen.dt)))
        if log_interval is None:
            log_interval = n_steps * scen.dt
        else:
            log_interval = scen.dt * max(1, int(round(log_interval / scen.dt)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = scen.run(log_interval=log_interval, **kw)
    except InputError as e:  # the drawn values are not a valid run: a status, not a crash
        cols, _, _, _, _ = sweep.draw(k)
        row = {**cols, "status": "invalid", "success": False, "message": str(e),
               "initial_error_deg": math.nan}
        return TrialRun(row, None, None)
    lm = res.loop_metrics
    final = lm.get("final_error_deg", math.nan)
    row = dict(cols)
    row["status"] = "ok" if res.success else "diverged"
    row["success"] = bool(res.success and final < sweep.max_final_error_deg)
    row["message"] = res.message
    for m in metric_names(sweep):
        row[m] = float(lm.get(m, math.nan))
    return TrialRun(row, res, scen)


# -- computing chunks (runs in worker processes) --------------------------------------------------

_WORKER_SWEEPS: dict[str, Sweep] = {}


def _worker_sweep(normalized: dict, digest: str) -> Sweep:
    sw = _WORKER_SWEEPS.get(digest)
    if sw is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sw = from_dict(normalized, source="sweep")
        if sw.digest != digest:
            from so3control._version import __version__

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
        row, res, _ = run_trial(sw, k)
        for n in names:
            columns[n].append(row.get(n, math.nan if n not in ("message", "status") else ""))
        if res is not None:
            steps += int(res.info.get("steps", 0))
    return {"start": start, "stop": stop, "columns": columns, "steps": steps,
            "seconds": time.perf_counter() - t0, "source_hash": _SOURCE_HASH.hex(), "pid": os.getpid()}


# -- planning -----------------------------------------------------------------------------------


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


# -- running ------------------------------------------------------------------------------------


def load_kernels(sweep: Sweep) -> None:
    """Compile (or load from the cache) the compiled loop in this process: a one-step run of the
    base scenario. Forked workers then inherit the kernels instead of loading them each."""
    base = sweep.base
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base.run(duration=base.dt, log_interval=base.dt)


def interruptible(fn, *args):
    """fn(*args) in a thread of its own while this one waits, so that Ctrl-C (or SIGTERM, SIGHUP) is
    handled at once: a compile spends seconds in LLVM, and a signal waits for the thread that
    receives it to come back to Python (measured: 3.4 to 4.3 s on a cold cache), whereas a
    wait on a thread returns to it within 50 ms. Interrupted, the thread is left to end with the
    process (a daemon: a compile only writes numba's own cache)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return fn(*args)
    box = {}

    def target():
        try:
            box["value"] = fn(*args)
        except BaseException as e:  # noqa: BLE001 - raised again in the caller's thread
            box["error"] = e

    thread = threading.Thread(target=target, name="so3control-load", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(0.05)
    if "error" in box:
        raise box["error"]
    return box.get("value")


def run(sweep: Sweep, out, *, workers: int | None = None, scheduler: str | None = None,
        chunk_size: int | None = None, spec_arg: str | None = None, report: bool = True,
        plots: bool = True, stream=None,
        scheduler_timeout: float = executors.DEFAULT_SCHEDULER_TIMEOUT) -> dict:
    """Run (or resume) the sweep into ``out``; returns a summary dict (an
    ``so3control.apps.html.Summary``: in a notebook it shows the figures of the report page).

    workers: local processes (default all cores; 1 runs in this process). scheduler: a Dask
    scheduler address (then ``workers`` is ignored); every wait on it is bounded by
    ``scheduler_timeout`` [s], and a cluster that cannot be reached, does not answer, has no
    workers or loses them raises ``ClusterError`` saying how many trials are saved. A sweep beyond
    its [limits] or a malformed scheduler address is refused (InputError) before anything is
    written. Raises KeyboardInterrupt after saving the finished chunks when interrupted."""
    from so3control._jit import _SOURCE_HASH

    sweep.check_size()
    stream = sys.stderr if stream is None else stream
    spec_arg = spec_arg or sweep.name
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {workers}")
    if scheduler:
        executors.check_address(scheduler)
        if not (isinstance(scheduler_timeout, (int, float)) and scheduler_timeout > 0):
            raise InputError(f"`scheduler_timeout` must be a positive number of seconds, got {scheduler_timeout!r}")
    rd = ResultsDir(out, sweep)
    rd.open(spec_arg)
    client = None
    try:
        rd.check_chunks()
        missing = rd.missing()
        if scheduler and missing:
            try:
                client = executors.dask_client(scheduler, scheduler_timeout)
                n_workers = executors.dask_threads(client, scheduler, scheduler_timeout)
            except executors.ClusterError as e:
                raise _with_saved(e, rd) from None
        else:
            n_workers = workers or executors.cpu_count()
        size = chunk_size or default_chunk_size(len(missing), n_workers)
        pieces = plan_chunks(missing, size)
        where = f"Dask at {scheduler}" if scheduler else f"{n_workers} local worker(s)"
        if missing:
            print(f"sweep {sweep.name}: {sweep.n_trials:,} trials, {len(missing):,} to compute "
                  f"in {len(pieces)} chunks on {where}", file=stream, flush=True)
            if client is None:
                interruptible(load_kernels, sweep)  # here, once, before any fork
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

        normalized, digest = sweep.normalized(), sweep.digest
        _WORKER_SWEEPS.clear()
        _WORKER_SWEEPS[digest] = sweep  # this process and forked workers need not parse it again
        args = (normalized, digest)
        t0 = time.perf_counter()
        try:
            if not pieces:
                pass
            elif client is not None:
                executors.run_dask(client, compute_chunk, args, pieces, on_done, scheduler, scheduler_timeout)
            elif n_workers == 1 or len(pieces) == 1:
                executors.run_serial(compute_chunk, args, pieces, on_done)
            else:
                executors.run_pool(compute_chunk, args, pieces, min(n_workers, len(pieces)), on_done, stream)
        except KeyboardInterrupt:
            if progress:
                progress.close()
            saved = sweep.n_trials - len(rd.missing())
            print(f"interrupted: {saved:,} of {sweep.n_trials:,} trials are saved in {rd.out}; "
                  "run the same command to resume", file=stream, flush=True)
            raise
        except executors.ClusterError as e:
            if progress:
                progress.close()
            raise _with_saved(e, rd) from None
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
            summary["report"] = str(write_report(table, sweep, rd.out, spec_arg, plots=plots))
        from so3control.apps.html import Summary

        return Summary(summary)  # a dict; in a notebook it shows the figures of the directory's report page
    finally:
        if client is not None:
            executors.close_client(client, scheduler_timeout)
        rd.close()


def _with_saved(e: Exception, rd: ResultsDir) -> executors.ClusterError:
    """The cluster's error, with what is saved and how to resume."""
    n = rd.sweep.n_trials
    saved = n - len(rd.missing())
    return executors.ClusterError(f"{e}; {saved:,} of {n:,} trials are saved in {rd.out}: run the same command to "
                                  "resume (once the cluster works, or without --scheduler to run here)")


_TRIAL_FILE = re.compile(r"^(?:trial\.parquet|timeseries\.csv|metrics\.json|[^/]+\.png|report\.html)$")


def run_single(sweep: Sweep, k: int, out, plots: bool = True) -> tuple[dict, object]:
    """Rerun trial k alone with a full log: timeseries.csv, metrics.json, trial.parquet (the row).
    The folder is locked meanwhile (``FolderLock``) and a link in it is refused (``refuse_links``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        clear_temporaries(out, _TRIAL_FILE.match)  # the folder may hold the user's files: ours only
        refuse_links(out)
        return _run_single(sweep, k, out, plots)


def _run_single(sweep: Sweep, k: int, out: Path, plots: bool) -> tuple[dict, object]:
    row, res, scen = run_trial(sweep, k, log_interval=sweep.base.log_interval)
    rd = ResultsDir(out, sweep)
    atomic_write_table(out / "trial.parquet", rd.to_table({n: [row.get(n)] for n, _ in sweep.schema()}))
    if res is not None:
        res.to_csv(out / "timeseries.csv")
        # the trial's own scenario: its onset may be one of the drawn values
        meta = {"trial": row, "run": res.summary()}
        if plots:
            from so3control.apps.plotting import paper_figures

            paper_figures(res, out, title=f"{sweep.name}, trial {k}")
    else:
        meta = {"trial": row}
    from so3control.loop.results import _jsonable

    atomic_write_bytes(out / "metrics.json", (json.dumps(_jsonable(meta), indent=2) + "\n").encode())
    if plots and res is not None:
        from so3control.apps import html

        html.build(out)
    return row, res
