"""Tuning: a small study improves on its start where a better gain is known; resume after kill -9
(a real subprocess) gives the uninterrupted study; a changed spec is refused; the same seed gives
the same study with 1 and 2 workers and on a Dask LocalCluster; bad specs are one line and exit 2;
the theory's constraints bound the search space; the tuned gains run in compare --tuned."""

import io
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from so3control.apps import tune
from so3control.cli import main
from so3control.exceptions import InputError

pytest.importorskip("optuna")

# Short runs: the paper's scenario for 3 s at dt = 2e-3 with its disturbance from 1 s. The
# geometric PD's default k_R = 8.81 is known to be beaten on RMS error by a stiffer k_R.
SMALL = """
name = "small"
seed = 1
samples = {samples}
scenario = "paper"

[scenario_overrides]
"simulation.dt" = 2e-3
"simulation.duration" = 3.0
"disturbance.0.onset" = 1.0

[controller]
type = "geometric_pd"

[[gain]]
name = "k_R"
low = 1.0
high = 40.0
log = true

[[gain]]
name = "k_Omega"
low = 0.5
high = 10.0
log = true

[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.8
high = 1.2

[[objective]]
metric = "{metric}"
statistic = "{statistic}"

[constraints]
max_peak_torque = 20.0

[search]
trials = {trials}
batch = 4

[validation]
samples = 4
"""


def write_spec(tmp_path, name="spec.toml", text=None, **fmt):
    fmt = {"samples": 3, "metric": "rms_error_deg", "statistic": "mean", "trials": 12, **fmt}
    p = tmp_path / name
    p.write_text(textwrap.dedent(text if text is not None else SMALL.format(**fmt)))
    return p


def study_table(out):
    t = pq.read_table(out / "trials.parquet").to_pydict()
    return [(n, s, round(a, 12), round(b, 12), o) for n, s, a, b, o in
            zip(t["number"], t["status"], t["gain.k_R"], t["gain.k_Omega"], t["objective.mean(rms_error_deg)"])]


def test_small_study_improves_on_its_start(tmp_path):
    spec = tune.load(write_spec(tmp_path, trials=16))
    s = tune.run(spec, tmp_path / "out", workers=1, progress=False, plots=False)
    t = pq.read_table(tmp_path / "out" / "trials.parquet").to_pydict()
    assert t["start"][0] and t["gain.k_R"][0] == pytest.approx(8.81)  # the preset is candidate 0
    start = t["objective.mean(rms_error_deg)"][0]
    ok = [v for v, st in zip(t["objective.mean(rms_error_deg)"], t["status"]) if st == "ok"]
    assert min(ok) < 0.8 * start
    (entry,) = s["results"]
    v = entry["validation"]
    assert v["tuned"]["objective"][0] < v["start"]["objective"][0]  # on fresh samples too
    assert entry["best"]["gains"]["k_R"] > 8.81
    # best.toml is a scenario that runs as it is, with the tuned gains
    from so3control.loop import scenario as sc

    best = sc.load(tmp_path / "out" / "best.toml")
    assert best.controller.gains.k_R == pytest.approx(entry["best"]["gains"]["k_R"])
    assert best.run().success
    assert (tmp_path / "out" / "report.md").read_text().count("Validation") == 1


def test_same_seed_same_study_with_1_and_2_workers(tmp_path):
    spec = tune.load(write_spec(tmp_path, trials=8))
    tune.run(spec, tmp_path / "w1", workers=1, progress=False, plots=False)
    tune.run(spec, tmp_path / "w2", workers=2, progress=False, plots=False)
    assert study_table(tmp_path / "w1") == study_table(tmp_path / "w2")


def test_changed_spec_is_refused(tmp_path):
    p = write_spec(tmp_path, trials=4)
    tune.run(tune.load(p), tmp_path / "out", workers=1, progress=False, outputs=False)
    changed = tune.load(write_spec(tmp_path, name="changed.toml", trials=4, statistic="max"))
    with pytest.raises(InputError, match="different tuning .*objective"):
        tune.run(changed, tmp_path / "out", workers=1, progress=False, outputs=False)
    # a larger budget is the same study, continued
    s = tune.run(tune.load(p).with_trials(8), tmp_path / "out", workers=1, progress=False, plots=False)
    assert len(s["results"][0]["candidates"]) == 8


def test_resume_after_kill_9_gives_the_uninterrupted_study(tmp_path):
    import optuna

    p = write_spec(tmp_path, trials=24, samples=4)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(os.path.dirname(tune.__file__).rsplit("/so3control", 1)[0]),
                                                        os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "so3control.cli", "tune", str(p), "--out", str(out), "--workers", "2", "--no-plots"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    n = 0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
        try:
            s = optuna.load_study(study_name="geometric_pd", storage=f"sqlite:///{out / 'study.db'}")
            n = sum(t.state.name == "COMPLETE" for t in s.get_trials(deepcopy=False))
        except Exception:  # noqa: BLE001 - not created yet
            continue
        if n >= 6:
            break
    assert proc.poll() is None, "the study finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 6 <= n < 24
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "resuming" in r.stderr
    tune.run(tune.load(p), tmp_path / "straight", workers=1, progress=False, plots=False)
    assert study_table(out) == study_table(tmp_path / "straight")


def test_dask_local_cluster_gives_the_local_study(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = tune.load(write_spec(tmp_path, trials=4, samples=2))
    tune.run(spec, tmp_path / "local", workers=1, progress=False, plots=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as cluster:
        tune.run(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, plots=False)
    assert study_table(tmp_path / "local") == study_table(tmp_path / "dask")


@pytest.mark.parametrize("change, message", [
    (("name = \"k_R\"", "name = \"k_RR\""), "not a gain of 'geometric_pd'; did you mean 'k_R'"),
    (("low = 1.0\nhigh = 40.0", "low = 40.0\nhigh = 1.0"), "low = 40 must be below high = 1"),
    (("metric = \"rms_error_deg\"", "metric = \"rms_eror_deg\""), "not a metric; did you mean 'rms_error_deg'"),
    (("statistic = \"mean\"", "statistic = \"avg\""), "is not a statistic"),
    (("samples = 3", "samples = 0"), "`samples` must be a whole number ≥ 1"),
    (("low = 1.0\nhigh = 40.0", "low = -1.0\nhigh = 40.0\nlog = false"), "outside what the theory allows"),
])
def test_bad_specs_are_one_line_and_exit_2(tmp_path, capsys, change, message):
    text = SMALL.format(samples=3, metric="rms_error_deg", statistic="mean", trials=4)
    old, new = change
    if "log = false" in new:
        text = text.replace("low = 1.0\nhigh = 40.0\nlog = true", new)
    else:
        assert old in text
        text = text.replace(old, new, 1)
    p = write_spec(tmp_path, text=text)
    assert main(["tune", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "out").exists()


PAPER = """
samples = 1
scenario = "paper"
[controller]
type = "continuous_smc"
preset = "paper"
[[gain]]
{gain}
[[objective]]
metric = "rms_error_deg"
"""


@pytest.mark.parametrize("gain, message", [
    ('name = "xi"\nlow = 0.2\nhigh = 1.2', "xi"),  # 0 < ξ < 1
    ('name = "k_c"\nlow = 0.5\nhigh = 4.0', "k_c"),  # Levant's differentiator needs k_c > 1
    ('name = "a"\nlow = 9\nhigh = 13', "pair"),  # a and b only together
])
def test_bounds_the_theory_forbids_are_refused(tmp_path, gain, message):
    with pytest.raises(InputError, match=message):
        tune.loads(PAPER.format(gain=gain))


def test_the_space_proposes_only_what_the_theory_allows():
    t = tune.loads(PAPER.format(gain='name = ["a", "b"]\nmax = 15\n[[gain]]\nname = "k_c"\nlow = 1.01\nhigh = 5.0'))
    (pair, kc) = t.studies[0].space.gains
    ratios = [a / b for a, b in pair.pairs]
    assert (11, 7) in pair.pairs and ratios == sorted(ratios)
    assert all(a % 2 and b % 2 and 1 < a / b < 2 for a, b in pair.pairs)
    assert kc.distribution().low > 1.0


def test_compare_tuned_uses_the_tuned_gains(tmp_path):
    spec = tune.load(write_spec(tmp_path, trials=4))
    s = tune.run(spec, tmp_path / "out", workers=1, progress=False, plots=False)
    from so3control.apps.compare import load_suite

    suite, labels = tune.apply_tuned(load_suite("standard"), tmp_path / "out")
    assert labels == ["geometric PD"]
    pd = next(c for c in suite.controllers if c.label == "geometric PD")
    assert pd.gains["k_R"] == pytest.approx(s["results"][0]["best"]["gains"]["k_R"])
    assert not math.isnan(pd.gains["k_Omega"])


@pytest.mark.parametrize("name", ["paper_differentiator", "crazyflie_attitude", "fair_standard"])
def test_builtin_specs_load(name):
    t = tune.load(name)
    assert name in tune.builtin_names()
    for st in t.studies:
        assert st.space.start_params() is not None or st.space.preset == "paper"  # the printed k_c is outside


def test_two_objectives_give_a_pareto_front(tmp_path):
    text = SMALL.format(samples=2, metric="rms_error_deg", statistic="mean", trials=8).replace(
        "[constraints]", "[[objective]]\nmetric = \"max_abs_tau\"\nstatistic = \"max\"\n\n[constraints]")
    spec = tune.load(write_spec(tmp_path, text=text.replace("[search]", "[search]\nsampler = \"motpe\"")))
    s = tune.run(spec, tmp_path / "out", workers=1, progress=False, plots=False)
    (entry,) = s["results"]
    front = {c["number"] for c in entry["front"]}
    assert entry["best"]["number"] in front and "knee" in entry["rule"]
    ok = [c for c in entry["candidates"] if c["status"] == "ok"]
    for c in ok:  # nothing feasible dominates a front point
        for f in entry["front"]:
            assert not (c["objective"][0] < f["objective"][0] and c["objective"][1] < f["objective"][1])
    import tomllib

    points = tomllib.loads((tmp_path / "out" / "pareto.toml").read_text())["point"]
    assert {p["candidate"] for p in points} == front and sum(p["chosen"] for p in points) == 1


@pytest.mark.parametrize("damage", ["truncate", "random", "header"])
def test_a_damaged_study_is_refused_in_one_line_that_says_how_to_start_over(tmp_path, damage, capsys):
    p = write_spec(tmp_path, trials=4)
    out = tmp_path / "out"
    tune.run(tune.load(p), out, workers=1, progress=False, outputs=False)
    db = out / "study.db"
    data = db.read_bytes()
    damaged = {"truncate": data[: len(data) // 3], "random": np.random.default_rng(0).bytes(len(data)),
               "header": b"SQLite format 2\x00" + data[16:]}[damage]
    db.write_bytes(damaged)
    capsys.readouterr()
    assert main(["tune", str(p), "--out", str(out), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "study.db" in err and "to start the tuning over" in err


def test_a_zero_length_study_is_not_called_a_resume(tmp_path):
    p = write_spec(tmp_path, trials=4)
    out = tmp_path / "out"
    tune.run(tune.load(p), out, workers=1, progress=False, outputs=False)
    (out / "study.db").write_bytes(b"")
    stream = io.StringIO()
    tune.run(tune.load(p), out, workers=1, progress=False, outputs=False, stream=stream)
    assert "resuming" not in stream.getvalue()
    stream = io.StringIO()
    tune.run(tune.load(p), out, workers=1, progress=False, outputs=False, stream=stream)
    assert "(resuming)" in stream.getvalue()


def test_without_optuna_tune_is_one_line_and_writes_nothing(tmp_path):
    """After `pip install .` alone Optuna is missing: simulated by hiding it from the import system."""
    code = ("import sys, importlib.abc\n"
            "class Hide(importlib.abc.MetaPathFinder):\n"
            "    def find_spec(self, name, path, target=None):\n"
            "        if name == 'optuna' or name.startswith('optuna.'):\n"
            "            raise ModuleNotFoundError(name)\n"
            "sys.meta_path.insert(0, Hide())\n"
            "import importlib.util\n"
            "importlib.util.find_spec = (lambda f: (lambda n, *a: None if n == 'optuna' else f(n, *a)))("
            "importlib.util.find_spec)\n"
            "from so3control.cli import main\n"
            f"sys.exit(main(['tune', 'paper_differentiator', '--out', {str(tmp_path / 'o')!r}]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().endswith("pip install 'so3control[tune]' (or pip install optuna)")
    assert "Traceback" not in p.stderr and not (tmp_path / "o").exists()


def test_a_constraint_broken_on_validation_is_named_with_its_value(tmp_path):
    """The chosen point met the spec's constraints on the search's samples; scored on fresh samples
    it may not, and then the summary and report say which and by how much."""
    from so3control.apps.tune.evaluate import ALL_METRICS, score
    from so3control.apps.tune.outputs import broken_constraints

    spec = tune.load(write_spec(tmp_path))
    run = dict.fromkeys(ALL_METRICS, 1.0)
    runs = [{**run, "status": "ok", "max_abs_tau": v} for v in (5.0, 25.0, 7.0)]  # the bound: 20 N·m
    sc = score(spec, runs)
    assert sc["status"] == "infeasible"
    (line,) = broken_constraints(spec, sc)
    assert "peak torque ≤ 20 N·m" in line and "25" in line
    assert broken_constraints(spec, score(spec, runs[:1])) == []


def test_a_tune_with_no_feasible_candidate_says_why_exits_1_and_lists_only_what_it_wrote(tmp_path, capsys):
    """It ended 'no feasible candidate', exit 0, and printed 'wrote .../: best.toml' that it never
    wrote. Every candidate here breaks a constraint (a peak torque no law meets), and all 4 are the
    random start-up draws (startup_trials defaults to 2 x 2 gains + 2 = 6 ≥ 4)."""
    text = SMALL.format(samples=2, metric="rms_error_deg", statistic="mean", trials=4)
    p = write_spec(tmp_path, text=text.replace("max_peak_torque = 20.0", "max_peak_torque = 1e-6"))
    out = tmp_path / "out"
    assert main(["tune", str(p), "--out", str(out), "--no-plots"]) == 1
    got = capsys.readouterr()
    assert not (out / "best.toml").exists()
    line = next(x for x in got.out.splitlines() if x.startswith("wrote "))
    assert "best.toml" not in line and "trials.parquet" in line
    assert "no feasible candidate in 4: 4 infeasible (e.g. violates" in got.out
    assert "All 4 were random start-up draws (search.startup_trials = 6" in got.out
    assert got.err.splitlines()[-1] == "so3control tune: no feasible candidate, so no tuned gains (see the line above)"


def test_best_toml_is_named_as_tuned_writes_matrices_as_rows_and_run_says_which_gains_are_set(tmp_path, capsys):
    """best.toml kept the scenario's own name ('paper'), wrote J one number a line, and `run` on it
    said 'geometric_pd (lee2010)' as if the preset's gains ran."""
    import tomllib

    p = write_spec(tmp_path, trials=4, samples=2)
    out = tmp_path / "out"
    assert main(["tune", str(p), "--out", str(out), "--no-plots"]) == 0
    text = (out / "best.toml").read_text()
    raw = tomllib.loads(text)
    assert raw["name"] == "paper_tuned"
    assert "    [0.1, 0.0, 0.0],\n    [0.0, 0.1, 0.0],\n    [0.0, 0.0, 0.15],\n" in text
    assert raw["plant"]["J"] == [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.15]]
    capsys.readouterr()
    assert main(["run", str(out / "best.toml"), "--out", str(tmp_path / "run"), "--no-plots", "--duration", "0.1"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    k_R = raw["controller"]["gains"]["k_R"]
    assert first.startswith("running paper_tuned: geometric_pd (preset lee2010; gains set: "
                            f"k_R = {k_R:.4g}, k_Omega = ")
