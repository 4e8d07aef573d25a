"""The results directory of a tuning run and the Optuna studies in it.

    DIR/tune.json       the normalized spec and its digest; a different spec is refused
    DIR/.lock           held by the one process that runs the study
    DIR/study.db        the Optuna studies (SQLite), one per tuned controller, named by its label

Every candidate is told to its study as soon as its batch is scored (SQLite commits each write),
so a run killed at any moment (kill -9 included) loses at most the batch being evaluated. Its
candidates were asked already; they are found RUNNING when the same command starts again and are
evaluated first, with the parameters they were asked with.

The sampler is made afresh, seeded by ``SeedSequence(seed, spawn_key=(n,))``, before trial n is
asked (the first ``search.startup_trials`` are random draws keyed by trial and gain, whatever the
order of asking): every proposal is a function of the spec and of the trials told before it, so a resumed
study proposes what the uninterrupted one would have, and the study does not depend on how many
workers evaluate the candidates (a fixed batch is asked, its results are told in ask order).
"""

from __future__ import annotations

import math
import warnings

from so3control._files import ManifestDir
from so3control.apps.sweep.sampling import trial_seed
from so3control.apps.tune.spec import FORMAT, StudySpec, Tune
from so3control.exceptions import InputError

PENALTY = 1e9  # the value told for a candidate that is infeasible, diverged or invalid


def keyed_random_sampler(seed: int, number: int):
    """A random sampler whose draw for (trial ``number``, parameter name) depends on nothing else,
    not on the order in which the parameters are asked: a trial whose asking was cut short by a
    kill is completed on resume with the values the uninterrupted run gave it."""
    import zlib

    import numpy as np
    import optuna
    from optuna.distributions import FloatDistribution, IntDistribution

    class KeyedRandomSampler(optuna.samplers.BaseSampler):
        def infer_relative_search_space(self, study, trial):
            return {}

        def sample_relative(self, study, trial, search_space):
            return {}

        def sample_independent(self, study, trial, name, dist):
            u = np.random.default_rng([seed, number, zlib.crc32(name.encode())]).random()
            if isinstance(dist, IntDistribution):
                if dist.log:  # uniform in log over [low − ½, high + ½], rounded
                    lo, hi = math.log(max(dist.low - 0.5, 1e-9)), math.log(dist.high + 0.5)
                    return int(min(max(round(math.exp(lo + u * (hi - lo))), dist.low), dist.high))
                return int(dist.low + min(int(u * (dist.high - dist.low + 1)), dist.high - dist.low))
            if isinstance(dist, FloatDistribution):
                if dist.log:
                    return float(math.exp(math.log(dist.low) + u * (math.log(dist.high) - math.log(dist.low))))
                return float(dist.low + u * (dist.high - dist.low))
            raise TypeError(f"unsupported distribution {dist!r}")

    return KeyedRandomSampler()


def sampler_for(tune: Tune, number: int, start: dict | None):
    """The sampler that proposes trial ``number``: keyed random draws for the first
    ``search.startup_trials``, then the spec's sampler, seeded by the trial number."""
    import optuna

    seed = trial_seed(tune.seed, number) % 2**32
    if number < tune.startup_trials or tune.sampler == "random":
        return keyed_random_sampler(tune.seed, number)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # experimental-feature notices (multivariate TPE)
        if tune.sampler == "tpe":
            return optuna.samplers.TPESampler(seed=seed, n_startup_trials=1, multivariate=True)
        if tune.sampler == "motpe":
            return optuna.samplers.TPESampler(seed=seed, n_startup_trials=1)
        if tune.sampler == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=0, x0=start,
                                                popsize=max(tune.batch, 4))
        if tune.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed, population_size=max(2 * tune.batch, 4))
    raise AssertionError(tune.sampler)


class TuneDir(ManifestDir):
    """DIR of one tuning run: the manifest (``sweep.storage.ManifestDir``), the lock and the studies."""

    MANIFEST = "tune.json"
    WHAT = "tuning"

    def __init__(self, out, tune: Tune):
        super().__init__(out, FORMAT)
        self.tune = tune
        self.db_path = self.out / "study.db"

    @property
    def storage_url(self) -> str:
        return f"sqlite:///{self.db_path.resolve()}"

    def open(self, spec_arg: str) -> bool:
        """Create or check DIR (refusing another spec's study, or a damaged study.db) and lock it.
        True when resuming: a study.db with something in it is there."""
        self.open_manifest(self.tune.digest, self.tune.normalized(), name=self.tune.name, spec_arg=spec_arg)
        try:
            return self._check_db()
        except BaseException:
            self.close()
            raise

    def _check_db(self) -> bool:
        import sqlite3

        if not self.db_path.exists():
            return False
        if self.db_path.stat().st_size == 0:  # created, nothing written (killed at once): no study to resume
            self.db_path.unlink()
            return False
        fix = f"delete {self.db_path} to start the tuning over (or use a new --out)"
        with open(self.db_path, "rb") as f:
            if f.read(16) != b"SQLite format 3\x00":
                raise InputError(f"{self.db_path} is not an SQLite database (damaged or another file); {fix}")
        try:
            with sqlite3.connect(f"file:{self.db_path}?mode=ro", uri=True, timeout=60) as con:
                check = con.execute("PRAGMA quick_check").fetchone()[0]
                tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.Error as e:
            raise InputError(f"{self.db_path} cannot be read ({e}); {fix}") from None
        if check != "ok":
            raise InputError(f"{self.db_path} is damaged (SQLite: {check}); {fix}")
        if tables and "studies" not in tables:
            raise InputError(f"{self.db_path} holds no Optuna study (tables {sorted(tables)}); {fix}")
        return bool(tables)

    def study(self, st: StudySpec, create: bool = True):
        """The Optuna study of one controller (created, with the starting point enqueued first, when new)."""
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        directions = [o.direction for o in self.tune.objectives]
        storage = optuna.storages.RDBStorage(self.storage_url, engine_kwargs={"connect_args": {"timeout": 60}})
        names = optuna.get_all_study_names(storage)
        if st.label in names:
            return optuna.load_study(study_name=st.label, storage=storage)
        if not create:
            return None
        study = optuna.create_study(study_name=st.label, storage=storage, directions=directions)
        study.set_user_attr("digest", self.tune.digest)
        start = st.space.start_params()
        if start is not None:
            study.enqueue_trial(start, user_attrs={"start": True})
        return study


def told(study) -> list:
    """The trials told (complete or failed), by number."""
    from optuna.trial import TrialState

    return [t for t in study.get_trials(deepcopy=False) if t.state in (TrialState.COMPLETE, TrialState.FAIL)]

