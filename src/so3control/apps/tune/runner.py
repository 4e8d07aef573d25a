"""Running a tuning study: ask a batch, evaluate it anywhere, tell it in ask order; resumable.

``run`` opens the directory (``study``), loads the compiled loops and the samples once (before any
fork), then for each controller asks fixed batches of ``search.batch`` candidates, evaluates every
(candidate, scenario, sample) run on an executor of ``so3control.apps.executors`` (this process,
a fork pool, Dask), scores each candidate (``evaluate.score``) and tells the scores in ask order.
When the budget is spent it writes the outputs (``outputs``: best.toml, trials.parquet,
validation) and the report (``report``).
"""

from __future__ import annotations

import math
import sys
import time

from so3control.apps import executors
from so3control.apps.tune import evaluate as ev
from so3control.apps.tune.spec import Tune
from so3control.apps.tune.study import PENALTY, TuneDir, sampler_for, told
from so3control.exceptions import InputError


class Evaluator:
    """Runs batches of candidates of one tune on one executor; returns their runs per candidate."""

    def __init__(self, tune: Tune, workers: int, client=None, scheduler: str = "",
                 timeout: float = executors.DEFAULT_SCHEDULER_TIMEOUT):
        self.tune, self.workers, self.client = tune, workers, client
        self.scheduler, self.timeout = scheduler, timeout
        self.normalized, self.digest = tune.normalized(), tune.digest
        ev._SPECS.clear()
        ev._SPECS[self.digest] = tune  # this process and forked workers need not parse it again
        self.runs = 0
        self.seconds = 0.0

    def __call__(self, s: int, candidates: list[dict], first_sample: int, n_samples: int) -> list[list[dict]]:
        from so3control._jit import _SOURCE_HASH

        todo = ev.items(self.tune, s, len(candidates), first_sample, n_samples)
        n = len(todo)
        size = max(1, math.ceil(n / (4 * self.workers)))
        pieces = [(a, min(a + size, n)) for a in range(0, n, size)]
        rows: list = [None] * n
        own = _SOURCE_HASH.hex()

        def on_done(result):
            if result["source_hash"] != own:
                raise InputError("a worker runs other so3control sources than this machine; install the same "
                                 "version everywhere (its digest of the sources differs)")
            rows[result["start"]:result["stop"]] = result["rows"]

        args = (self.normalized, self.digest, s, candidates, first_sample, n_samples)
        t0 = time.perf_counter()
        if self.client is not None:
            executors.run_dask(self.client, ev.compute_piece, args, pieces, on_done, self.scheduler, self.timeout)
        elif self.workers == 1 or len(pieces) == 1:
            executors.run_serial(ev.compute_piece, args, pieces, on_done)
        else:
            executors.run_pool(ev.compute_piece, args, pieces, min(self.workers, len(pieces)), on_done, sys.stderr)
        self.seconds += time.perf_counter() - t0
        self.runs += n
        per = n // len(candidates)
        return [rows[j * per:(j + 1) * per] for j in range(len(candidates))]

    def prepare(self, first_sample: int, n_samples: int) -> None:
        """Draw every sample here once, before workers are forked (they inherit them)."""
        if self.client is not None:
            return
        for s, st in enumerate(self.tune.studies):
            for c in range(len(st.cases)):
                for k in range(first_sample, first_sample + n_samples):
                    ev._prepared(self.tune, self.digest, s, c, k)


def _tell(study, trial, tune: Tune, gains: dict, sc: dict) -> None:
    """Record a candidate's score on its trial and tell it (penalised when not feasible)."""
    import optuna

    trial.set_user_attr("gains", gains)
    trial.set_user_attr("status", sc["status"])
    trial.set_user_attr("message", sc["message"])
    trial.set_user_attr("metrics", {k: (v if math.isfinite(v) else None) for k, v in sc["metrics"].items()})
    trial.set_user_attr("objective", [v if math.isfinite(v) else None for v in sc["values"]])
    if sc["status"] == "ok":
        values = sc["values"]
    else:
        values = [PENALTY if o.direction == "minimize" else -PENALTY for o in tune.objectives]
    study.tell(trial.number, values, state=optuna.trial.TrialState.COMPLETE)


def best_so_far(study, tune: Tune) -> float | None:
    vals = [t.user_attrs.get("objective", [None])[0] for t in told(study) if t.user_attrs.get("status") == "ok"]
    vals = [v for v in vals if v is not None]
    if not vals:
        return None
    return min(vals) if tune.objectives[0].direction == "minimize" else max(vals)


def optimize(tune: Tune, rd: TuneDir, s: int, evaluate: Evaluator, progress: bool = True, stream=None) -> object:
    """Ask, evaluate and tell study s until ``tune.trials`` candidates are told; returns the study."""
    from optuna.trial import TrialState

    st = tune.studies[s]
    study = rd.study(st)
    dists = st.space.distributions()
    start = st.space.start_params()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=tune.trials, initial=min(len(told(study)), tune.trials), unit="cand",
                   desc=st.label[:28], file=stream or sys.stderr, dynamic_ncols=True, mininterval=0.5)
        best = best_so_far(study, tune)
        if best is not None:
            bar.set_postfix_str(f"best {best:.4g}")
    try:
        while True:
            trials = study.get_trials(deepcopy=False)
            running = sorted((t for t in trials if t.state == TrialState.RUNNING), key=lambda t: t.number)
            asked = sum(t.state != TrialState.WAITING for t in trials)
            if asked >= tune.trials and not running:
                break
            # batch b holds trials [b·B, (b+1)·B) (capped at the budget); the candidates a killed run had
            # asked already are RUNNING: they are evaluated again with their parameters, and the rest of
            # their batch is asked
            first = running[0].number if running else asked
            end = max(asked, min(tune.trials, (first // tune.batch + 1) * tune.batch))
            batch = [resumed_trial(study, tune, t, dists, start) for t in running]
            while asked < end:
                study.sampler = sampler_for(tune, asked, start)
                with OptunaQuiet():
                    t = study.ask(dists)
                batch.append((t, t.params))
                asked += 1
            if not batch:
                break
            gains = [st.space.decode(params) for _, params in batch]
            runs = evaluate(s, gains, 0, tune.samples)
            for (t, _), g, r in zip(batch, gains, runs):
                _tell(study, t, tune, g, ev.score(tune, r))
            if bar is not None:
                bar.update(len(batch))
                best = best_so_far(study, tune)
                bar.set_postfix_str(f"best {best:.4g}" if best is not None else "no feasible candidate yet")
    finally:
        if bar is not None:
            bar.close()
    return study


def resumed_trial(study, tune: Tune, frozen, dists: dict, start):
    """(trial, params) of a candidate a killed run had asked: its parameters as stored, any that the
    kill cut short drawn as the uninterrupted ask drew them (the same sampler, the same history)."""
    import optuna
    from optuna.distributions import IntDistribution

    study.sampler = sampler_for(tune, frozen.number, start)
    with OptunaQuiet():
        trial = optuna.trial.Trial(study, frozen._trial_id)
        for name, d in dists.items():
            if isinstance(d, IntDistribution):
                trial.suggest_int(name, d.low, d.high, log=d.log)
            else:
                trial.suggest_float(name, d.low, d.high, log=d.log)
    return trial, dict(trial.params)


class OptunaQuiet:
    """Silence Optuna's experimental-feature and independent-sampling warnings while asking."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore")
        return self

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)


def run(tune: Tune, out, *, workers: int | None = None, scheduler: str | None = None, spec_arg: str | None = None,
        progress: bool = True, outputs: bool = True, plots: bool = True, stream=None,
        scheduler_timeout: float = executors.DEFAULT_SCHEDULER_TIMEOUT) -> dict:
    """Run (or resume) the study into ``out``; returns a summary dict (an
    ``so3control.apps.html.Summary``: in a notebook it shows the figures of the report page).

    workers: local processes (default all cores; 1 runs here). scheduler: a Dask scheduler address
    (every wait bounded by ``scheduler_timeout`` [s]; a failing cluster is a ``ClusterError``)."""
    stream = sys.stderr if stream is None else stream
    spec_arg = spec_arg or tune.name
    require_optuna()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"--workers must be ≥ 1, got {workers!r}")
    if scheduler:
        executors.check_address(scheduler)
    rd = TuneDir(out, tune)
    resumed = rd.open(spec_arg)
    client = None
    try:
        if scheduler:
            client = executors.dask_client(scheduler, scheduler_timeout)
            n_workers = executors.dask_threads(client, scheduler, scheduler_timeout)
        else:
            n_workers = workers or executors.cpu_count()
        where = f"Dask at {scheduler}" if scheduler else f"{n_workers} local worker(s)"
        n_scen = len({c.label for st in tune.studies for c in st.cases})
        print(f"tune {tune.name}: {len(tune.studies)} controller(s), {tune.trials} candidates each, "
              f"{tune.samples} sample(s) of {n_scen} scenario(s) a candidate, batches of {tune.batch}, "
              f"{tune.sampler}, on {where}" + (" (resuming)" if resumed else ""), file=stream, flush=True)
        evaluate = Evaluator(tune, n_workers, client, scheduler or "", scheduler_timeout)
        if client is None:
            ev.preload(tune)
            evaluate.prepare(0, tune.samples + tune.validation_samples)
        t0 = time.perf_counter()
        studies = []
        try:
            for s in range(len(tune.studies)):
                studies.append(optimize(tune, rd, s, evaluate, progress, stream))
        except KeyboardInterrupt:
            print(f"interrupted: the candidates told so far are saved in {rd.db_path}; run the same command to "
                  "resume", file=stream, flush=True)
            raise
        except executors.ClusterError as e:
            raise executors.ClusterError(f"{e}; the candidates told so far are saved in {rd.db_path}: run the same "
                                         "command to resume (once the cluster works, or without --scheduler to run "
                                         "here)") from None
        seconds = time.perf_counter() - t0
        summary = {"out": str(rd.out), "seconds": seconds, "runs": evaluate.runs,
                   "runs_per_s": evaluate.runs / evaluate.seconds if evaluate.seconds > 0 else math.nan,
                   "workers": n_workers}
        if outputs:
            from so3control.apps.tune import outputs as out_mod

            summary.update(out_mod.write_all(tune, rd, studies, evaluate, spec_arg, plots=plots, stream=stream))
        from so3control.apps.html import Summary

        return Summary(summary)  # a dict; in a notebook it shows the figures of the directory's report page
    finally:
        if client is not None:
            executors.close_client(client, scheduler_timeout)
        rd.close()


def require_optuna() -> None:
    """Tuning needs Optuna (the ``tune`` extra): one line, before anything is written."""
    import importlib.util

    if importlib.util.find_spec("optuna") is None:
        raise InputError("tuning needs Optuna: pip install 'so3control[tune]' (or pip install optuna)")
