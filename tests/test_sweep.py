"""Sweeps: the spec's errors, one trial alone, resume after kill -9 and Ctrl-C, a changed spec
refused, a Dask LocalCluster giving the local table, the package's modules without an import
cycle, and one test per defect fixed (size limits, bad chunk files, 2 vs 2.0, --trial K's onset,
the Wilson interval, the matplotlib backend). Cluster failures: test_sweep_cluster.py."""

import ast
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pyarrow.parquet as pq
import pytest

import so3control.apps.sweep
from so3control.apps import sweep as sw
from so3control.cli import main
from so3control.exceptions import InputError, InputWarning

# Short trials (2 s at dt = 1e-3, disturbance from 1 s) keep the file fast on 2 cores.
SMALL = """
name = "small"
scenario = "paper"
trials = {trials}
seed = 3

[scenario_overrides]
"controller.preset" = "levant"
"simulation.dt" = 1e-3
"simulation.duration" = {duration}
"disturbance.0.onset" = 1.0

[[param]]
key = "initial.attitude"
dist = "uniform_so3"

[[param]]
key = "controller.gains.k_o"
dist = "loguniform"
low = 1.0
high = 10.0

[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.8
high = 1.2
"""


def write_spec(tmp_path, text=None, name="spec.toml", **fmt):
    fmt = {"trials": 24, "duration": 2.0, **fmt}
    p = tmp_path / name
    p.write_text(textwrap.dedent(text or SMALL.format(**fmt)))
    return p


def assert_tables_equal(a, b):
    """Same columns, types and values (NaN equal to NaN)."""
    assert a.schema.equals(b.schema, check_metadata=False)
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert list(x) == list(y), name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the small sweep, in this process."""
    d = tmp_path_factory.mktemp("ref")
    spec = write_spec(d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        sweep = sw.load(spec)
        summary = sw.run(sweep, d / "out", workers=1, chunk_size=5, report=False)
    return spec, sweep, pq.read_table(summary["table"])


# -- the spec -------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, message", [
    ('scenario = "paper"\ntrials = 3\ntrails = 4', "did you mean `trials`"),
    ('scenario = "paper"', "`trials` is required"),
    ('scenario = "papr"\ntrials = 3', "did you mean 'paper'"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "controller.gains.k_0"\ndist = "uniform"\nlow = 1\nhigh = 2',
     "did you mean `controller.gains.k_o`"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "initial.attitude"\ndist = "uniform_s03"',
     "did you mean 'uniform_so3'"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "initial.attitude"\ndist = "normal"\nstd = 1',
     "choose one of bounded_angle, uniform_so3"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "initial.attitude"\ndist = "bounded_angle"\nmax_deg = 270',
     "max_deg ≤ 180"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "initial.attitude"\ndist = "bounded_angle"\nmax_dg = 90',
     "unknown key `param[0].max_dg`; did you mean `max_deg`"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "controller.gains.k_o"\ndist = "uniform"\nlow = nan\nhigh = 2',
     "NaN and Inf are not allowed"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "disturbance.0.amplitude"\ndist = "uniform"\nlow = 0\n'
     'high = inf',
     "NaN and Inf are not allowed"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "controller.gains.k_o"\ndist = "uniform"\nlow = 3\nhigh = 2',
     "give low ≤ high"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "controller.gains.k_o"\ndist = "uniform"\nlow = -1\nhigh = 2',
     "`gains.k_o` must be positive"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "plant.J"\ndist = "scale_per_axis"\nlow = 0\nhigh = 2',
     "`param[0].low` must be positive"),
    ('scenario = "paper"\ntrials = 3\n[grid]\n"controller.gains.k_o" = [1, 2]', "takes `repeats`"),
    ('scenario = "paper"\n[grid]\n"controller.gains.k_o" = [1, -2]', "`gains.k_o` must be positive"),
    ('scenario = "paper"\n[grid]\n"initial.angel_deg" = [1, 2]', "did you mean `initial.angle_deg`"),
    ('scenario = "paper"\ntrials = 3\n[scenario_overrides]\n"controler.preset" = "levant"',
     "did you mean `controller`"),
    ('scenario = "paper"\ntrials = 3\n[success]\nmax_final_error = 1',
     "unknown key `success.max_final_error`; did you mean `max_final_error_deg`"),
    ('scenario = "paper"\ntrials = 3\n[[param]]\nkey = "disturbance.0.amplitude"\ndist = "random_seed"',
     "is for seed keys"),
])
def test_spec_errors_name_the_field_and_the_fix(text, message, quiet):
    with pytest.raises(InputError) as e:
        sw.loads(text)
    assert message in str(e.value), str(e.value)
    assert "\n" not in str(e.value)


def test_cli_reports_spec_error_in_one_line(tmp_path, capsys):
    spec = write_spec(tmp_path, 'scenario = "paper"\ntrials = 3\n[[param]]\nkey = "initial.atitude"\n'
                                'dist = "uniform_so3"\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("so3control: error:") and "did you mean `initial.attitude`" in err
    assert main(["sweep", "paper_large_angle", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'paper_large_angles'" in capsys.readouterr().err


def test_builtin_sweeps_load_and_normalized_spec_is_a_fixed_point(quiet):
    assert "paper_large_angles" in sw.builtin_names()
    for name in sw.builtin_names():
        s = sw.load(name)
        again = sw.from_dict(s.normalized())
        assert again.digest == s.digest
        assert again.draw(3)[0] == s.draw(3)[0]
    big = sw.load("paper_large_angles")
    assert big.n_trials == 10_000 and big.base.dt == 1e-3 and big.base.duration == 20.0
    assert big.base.controller.preset == "levant" and big.base.control == "continuous"


def test_grid_order_repeats_and_columns(tmp_path, quiet):
    s = sw.loads("""
        scenario = "paper"
        repeats = 2
        [grid]
        "initial.angle_deg" = [10, 90, 170]
        "controller.gains.k_o" = [2, 4]
        [[param]]
        key = "initial.Omega"
        dist = "normal"
        std = 0.5
    """)
    assert s.n_trials == 3 * 2 * 2
    cols = [s.prepare(k)[0] for k in range(s.n_trials)]
    assert [(c["initial.angle_deg"], c["controller.gains.k_o"]) for c in cols[::2]] == \
        [(10, 2), (10, 4), (90, 2), (90, 4), (170, 2), (170, 4)]
    assert [c["repeat"] for c in cols[:4]] == [0, 1, 0, 1]
    for c in cols:  # the grid angle is the initial error angle, about a random axis
        assert math.isclose(c["initial_error_deg"], c["initial.angle_deg"], abs_tol=1e-6)
        assert math.isclose(sum(c[f"initial.axis_{a}"] ** 2 for a in "xyz"), 1.0)
    assert cols[0]["initial.Omega_x"] != cols[1]["initial.Omega_x"]
    with pytest.raises(InputError, match="sets `initial.angle_deg`, which"):
        sw.loads('scenario = "paper"\n[grid]\n"initial.angle_deg" = [1]\n[[param]]\nkey = "initial.attitude"\n'
                 'dist = "uniform_so3"')


def test_attitude_draws_follow_their_distributions(quiet):
    """uniform_so3 is Haar: P(angle ≤ θ) = (θ − sin θ)/π; bounded_angle is uniform in angle."""
    n = 3000
    s = sw.loads('scenario = "paper"\ntrials = 3000\n[[param]]\nkey = "initial.attitude"\ndist = "uniform_so3"')
    ang = np.sort(np.radians([s.draw(k)[0]["initial.angle_deg"] for k in range(n)]))
    cdf = (ang - np.sin(ang)) / np.pi
    assert np.max(np.abs(cdf - np.arange(1, n + 1) / n)) < 1.36 / math.sqrt(n) * 1.5  # KS, generous
    b = sw.loads('scenario = "paper"\ntrials = 3000\n[[param]]\nkey = "initial.attitude"\n'
                 'dist = "bounded_angle"\nmin_deg = 30\nmax_deg = 60')
    ang = np.sort([b.draw(k)[0]["initial.angle_deg"] for k in range(n)])
    assert 30 <= ang[0] and ang[-1] <= 60
    assert np.max(np.abs((ang - 30) / 30 - np.arange(1, n + 1) / n)) < 0.04
    # the error angle is the drawn angle: R0 = R_d(0) exp(angle hat(axis))
    cols = b.prepare(0)[0]
    assert math.isclose(cols["initial_error_deg"], cols["initial.angle_deg"], abs_tol=1e-6)


# -- running --------------------------------------------------------------------------------------


def test_trial_alone_equals_its_row(reference, tmp_path, capsys):
    spec, sweep, table = reference
    k = 7
    assert main(["sweep", str(spec), "--trial", str(k), "--out", str(tmp_path / "one"), "--no-plots"]) == 0
    one = pq.read_table(tmp_path / "one" / "trial.parquet")
    assert_tables_equal(one, table.slice(k, 1))
    assert (tmp_path / "one" / "timeseries.csv").exists()
    assert table.column("trial").to_pylist() == list(range(sweep.n_trials))
    assert table.column("seed").to_pylist()[k] == sweep.trial_seed(k)
    # success = not diverged and final error below the threshold (default 1°)
    ok = np.array(table.column("status").to_pylist()) == "ok"
    final = table.column("final_error_deg").to_numpy()
    assert table.column("success").to_pylist() == list(ok & (final < 1.0))


def test_only_missing_chunks_are_computed(reference, tmp_path, quiet):
    spec, sweep, table = reference
    out = tmp_path / "out"
    first = sw.run(sweep, out, workers=1, chunk_size=4, report=False)
    assert first["computed"] == sweep.n_trials
    chunks = sorted((out / "chunks").iterdir())
    chunks[1].unlink()
    chunks[4].unlink()
    (out / "chunks" / ".trials-0000000-0000004.parquet.123.part").write_bytes(b"half a file")
    again = sw.run(sweep, out, workers=2, chunk_size=3, report=False)  # other chunking, other workers
    assert again["computed"] == 8
    assert not list((out / "chunks").glob(".*.part"))
    assert_tables_equal(pq.read_table(out / "trials.parquet"), table)
    assert sw.run(sweep, out, report=False)["computed"] == 0
    assert sw.plan_chunks([0, 1, 2, 5, 6, 9], 2) == [(0, 2), (2, 3), (5, 7), (9, 10)]


def test_changed_spec_is_refused(reference, tmp_path, quiet):
    spec, sweep, table = reference
    out = tmp_path / "out"
    small = sweep.replace(trials=4)
    sw.run(small, out, workers=1, report=False)
    with pytest.raises(InputError, match=r"different sweep .*spec differs at `spec.trials`.*new --out"):
        sw.run(sweep, out, workers=1, report=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not a sweep directory"):
        sw.run(small, tmp_path / "other", report=False)


def _cli(spec, out, *extra):
    return [sys.executable, "-m", "so3control.cli", "sweep", str(spec), "--out", str(out), *extra]


def _wait_for_chunks(out, proc, n, timeout=120):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        d = out / "chunks"
        if d.exists() and len([p for p in d.iterdir() if p.name.startswith("trials-")]) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    raise AssertionError("no chunks written")


def test_kill_9_then_resume_gives_the_uninterrupted_table(tmp_path, quiet):
    psutil = pytest.importorskip("psutil")  # installed with dask.distributed (the test extra)

    spec = write_spec(tmp_path, trials=160, duration=40.0)
    out = tmp_path / "out"
    proc = subprocess.Popen(_cli(spec, out, "--workers", "2", "--chunk-size", "4", "--no-plots"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_chunks(out, proc, 3)
    workers = psutil.Process(proc.pid).children()
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    done = len(list((out / "chunks").glob("trials-*")))
    assert 0 < done < 40
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive  # the workers notice their parent's death and exit
    resumed = subprocess.run(_cli(spec, out, "--workers", "2", "--no-plots"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    computed = int(resumed.stdout.split("(")[1].split(" computed")[0].replace(",", ""))
    assert computed == 160 - 4 * done
    full = sw.run(sw.load(spec), tmp_path / "full", workers=1, report=False)
    assert_tables_equal(pq.read_table(out / "trials.parquet"), pq.read_table(full["table"]))


def test_ctrl_c_saves_what_is_finished(tmp_path, quiet):
    spec = write_spec(tmp_path, trials=160, duration=40.0)
    out = tmp_path / "out"
    # Ctrl-C as on a terminal: a shell's background job inherits SIGINT ignored, and Python keeps
    # an ignored SIGINT, so give the child the default disposition
    proc = subprocess.Popen(_cli(spec, out, "--workers", "2", "--chunk-size", "4", "--no-plots"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait_for_chunks(out, proc, 2)
    proc.send_signal(signal.SIGINT)
    # it finishes the chunks being computed first: on a cold compile cache (a fresh clone) that took
    # over 60 s once on this 2-core machine, within a second warm
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "run the same command to resume" in err and "Traceback" not in err
    saved = int(err.split("interrupted: ")[1].split(" of")[0].replace(",", ""))
    assert saved == 4 * len(list((out / "chunks").glob("trials-*"))) and 0 < saved < 160
    assert not list((out / "chunks").glob(".*.part"))


def test_report_and_grid_success_map(tmp_path, quiet):
    spec = write_spec(tmp_path, """
        name = "grid"
        scenario = "paper"
        repeats = 1
        [scenario_overrides]
        "controller.preset" = "levant"
        "simulation.dt" = 2e-3
        "simulation.duration" = 1.0
        [grid]
        "initial.angle_deg" = [20, 160]
        "controller.gains.k_o" = [2, 8]
        [[param]]
        key = "sensors.seed"
        dist = "random_seed"
    """)
    s = sw.run(sw.load(spec), tmp_path / "out", workers=1)
    text = (tmp_path / "out" / "report.md").read_text()
    for needle in ("## Success", "## Quantiles", "## Worst trials", "--trial", "grid_success.png",
                   "error_vs_angle.png", "hist_settling_time.png", "hist_peak_error.png"):
        assert needle in text
    for png in ("grid_success", "error_vs_angle", "hist_settling_time", "hist_peak_error"):
        assert (tmp_path / "out" / "figures" / f"{png}.png").stat().st_size > 1000
    t = pq.read_table(s["table"])
    assert t.schema.field("sensors.seed").type == "int64" and len(set(t.column("sensors.seed").to_pylist())) == 4


def test_dask_local_cluster_gives_the_local_table(reference, tmp_path, quiet):
    distributed = pytest.importorskip("dask.distributed")
    spec, sweep, table = reference
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        s = sw.run(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, chunk_size=5, report=False)
    assert s["computed"] == sweep.n_trials
    assert_tables_equal(pq.read_table(s["table"]), table)


def test_scenario_path_relative_to_spec_and_invalid_draws_are_rows(tmp_path, quiet):
    from so3control.loop import scenario as sc

    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "mine.toml").write_text(sc.builtin_text("paper"))
    spec = write_spec(tmp_path / "specs", """
        scenario = "mine.toml"
        trials = 8
        [scenario_overrides]
        "simulation.dt" = 2e-3
        "simulation.duration" = 0.5
        [[param]]
        key = "controller.gains.k_o"
        dist = "normal"
        mean = 0.5
        std = 2.0
    """)
    s = sw.run(sw.load(spec), tmp_path / "out", workers=1, report=False)
    t = pq.read_table(s["table"]).to_pylist()
    bad = [r for r in t if r["controller.gains.k_o"] <= 0]
    assert bad and all(r["status"] == "invalid" and "k_o" in r["message"] and not r["success"] for r in bad)
    assert all(r["status"] == "ok" for r in t if r["controller.gains.k_o"] > 0)


def test_sweep_modules_import_each_other_without_a_cycle():
    """Every import between the modules of so3control.apps.sweep (lazy ones inside functions too) points
    one way: the package's modules form a chain of layers, not a cycle."""
    folder = os.path.dirname(so3control.apps.sweep.__file__)
    modules = {f[:-3] for f in os.listdir(folder) if f.endswith(".py") and f != "__init__.py"}
    assert {"spec", "sampling", "storage", "runner", "report"} <= modules  # executors: so3control.apps.executors
    graph = {}
    for m in modules:
        tree = ast.parse(open(os.path.join(folder, f"{m}.py")).read())
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "so3control.apps.sweep":
                deps |= {a.name for a in node.names} & modules
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("so3control.apps.sweep."):
                deps.add(node.module.split(".")[3])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[3] for a in node.names if a.name.startswith("so3control.apps.sweep.")}
        graph[m] = deps - {m}
    done, path = set(), []

    def visit(m):
        assert m not in path, f"import cycle: {' -> '.join(path[path.index(m):] + [m])}"
        if m in done:
            return
        path.append(m)
        for d in sorted(graph[m]):
            visit(d)
        path.pop()
        done.add(m)

    for m in sorted(graph):
        visit(m)
    assert not os.path.exists(os.path.join(os.path.dirname(folder), "sweep_report.py"))


# -- defects: each test below failed before its fix -----------------------------------------------


def test_metric_names_are_the_simulators_without_running_it():
    """metric_names(sweep) is simulator.METRIC_NAMES; a fresh process with Scenario.run disabled
    still gets them (before: a one-step simulation was run to ask for them)."""
    code = textwrap.dedent("""
        import warnings
        warnings.simplefilter("ignore")
        from so3control.loop import scenario as sc, simulator
        from so3control.apps import sweep as sw
        def no_run(*args, **kwargs):
            raise AssertionError("metric_names ran a simulation")
        sc.Scenario.run = no_run
        s = sw.loads('scenario = "paper"\\ntrials = 3')
        assert sw.metric_names(s) == list(simulator.METRIC_NAMES), sw.metric_names(s)
        assert [c for c, _ in s.schema()][-len(simulator.METRIC_NAMES) - 1:-1] == list(simulator.METRIC_NAMES)
        print("ok")
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-2000:]


def test_a_sweep_too_large_is_refused_in_one_line_before_any_work(tmp_path, capsys):
    spec = write_spec(tmp_path, trials="1e12")
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    assert time.monotonic() - t0 < 30
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("so3control: error:") and "`trials`" in err and "limits.max_trials" in err, err
    assert not (tmp_path / "o").exists()  # nothing written


def test_size_limits_are_read_from_the_spec_and_are_not_its_identity(tmp_path, quiet):
    text = SMALL.format(trials=24, duration=2.0)
    s = sw.loads(text)
    few = sw.loads(text + "\n[limits]\nmax_trials = 10\n")
    with pytest.raises(InputError, match=r"24 trials .*`limits.max_trials` = 10") as e:
        sw.run(few, tmp_path / "a", workers=1, report=False)
    assert "\n" not in str(e.value)
    small_table = sw.loads(text + "\n[limits]\nmax_table_mb = 0.001\n")
    with pytest.raises(InputError, match=r"`limits.max_table_mb` = 0.001"):
        sw.run(small_table, tmp_path / "b", workers=1, report=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    raised = sw.loads(text + "\n[limits]\nmax_trials = 5000000\nmax_table_mb = 8192\n")
    assert raised.digest == s.digest  # raising a limit resumes the same sweep
    assert raised.replace(trials=5).max_trials == 5000000  # replace() keeps the limits
    with pytest.raises(InputError, match="unknown key `limits.max_trial`"):
        sw.loads(text + "\n[limits]\nmax_trial = 5\n")


def test_corrupt_and_foreign_chunks_are_recomputed_with_a_warning(reference, tmp_path):
    import pyarrow as pa

    spec, sweep, table = reference
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        sw.run(sweep, out, workers=1, chunk_size=4, report=False)
    chunks = sorted((out / "chunks").glob("trials-*.parquet"))
    data = chunks[1].read_bytes()
    chunks[1].write_bytes(data[: len(data) // 2])  # truncated
    chunks[2].write_bytes(b"")  # empty
    t = pq.read_table(chunks[4])  # another sweep's seeds
    seeds = pa.array([s ^ 1 for s in t.column("seed").to_pylist()], pa.int64())
    pq.write_table(t.set_column(t.schema.get_field_index("seed"), "seed", seeds), chunks[4])
    with pytest.warns(InputWarning) as record:
        again = sw.run(sweep, out, workers=1, report=False)
    text = " | ".join(str(w.message) for w in record)
    for c in (chunks[1], chunks[2], chunks[4]):
        assert c.name in text
    assert "not this sweep's seeds" in text and "recomputing" in text, text
    assert again["computed"] == 12
    assert_tables_equal(pq.read_table(out / "trials.parquet"), table)


def test_integer_and_float_numbers_are_the_same_spec(tmp_path, quiet):
    a = sw.load(write_spec(tmp_path, name="a.toml", trials=4, duration=2))
    b = sw.load(write_spec(tmp_path, name="b.toml", trials=4, duration=2.0))
    assert a.base.duration == b.base.duration == 2.0
    assert a.digest == b.digest
    assert sw.run(a, tmp_path / "out", workers=1, report=False)["computed"] == 4
    assert sw.run(b, tmp_path / "out", workers=1, report=False)["computed"] == 0  # resume accepted
    assert sw.from_dict(a.normalized()).digest == a.digest


def test_trial_alone_uses_its_own_disturbance_onset(tmp_path, quiet):
    spec = write_spec(tmp_path, SMALL.format(trials=4, duration=2.0) + textwrap.dedent("""
        [[param]]
        key = "disturbance.0.onset"
        dist = "uniform"
        low = 0.3
        high = 0.7
    """))
    assert main(["sweep", str(spec), "--trial", "2", "--out", str(tmp_path / "t"), "--no-plots"]) == 0
    meta = json.loads((tmp_path / "t" / "metrics.json").read_text())
    onset = meta["trial"]["disturbance.0.onset"]
    assert 0.3 <= onset <= 0.7
    assert meta["run"]["disturbance_onset"] == onset  # not the base scenario's 1.0


@pytest.mark.parametrize("k, n, low, high", [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605),
                                             (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_interval_matches_newcombe_1998(k, n, low, high):
    """Newcombe, Statistics in Medicine 17 (1998) 857-872, Table I, method 3 (Wilson score)."""
    from so3control.apps.sweep.report import wilson_interval

    lo, hi = wilson_interval(k, n)
    assert (round(lo, 4), round(hi, 4)) == (low, high)


def test_report_does_not_select_a_matplotlib_backend(reference, tmp_path):
    import matplotlib

    spec, sweep, table = reference
    before = matplotlib.get_backend()
    matplotlib.use("svg")  # a user's choice, as a notebook or an application makes it
    try:
        sw.write_report(table, sweep, tmp_path, str(spec), plots=True)
        assert matplotlib.get_backend() == "svg"
    finally:
        matplotlib.use(before)
    assert (tmp_path / "figures" / "error_vs_angle.png").read_bytes()[:4] == b"\x89PNG"
    assert "95 % interval" in (tmp_path / "report.md").read_text()


@pytest.mark.parametrize("extra, warned", [
    ({"repeats": 1, "grid": {"controller.preset": ["levant"]}}, False),  # every trial runs levant
    ({"trials": 2, "param": [{"key": "controller.preset", "dist": "choice", "values": ["levant"]}]}, False),
    ({"repeats": 1, "grid": {"controller.gains.k_c": [2.0, 3.0]}}, False),  # the printed k_c never runs
    ({"repeats": 1, "grid": {"controller.preset": ["paper", "levant"]}}, True),  # half the trials run it
    ({"trials": 2, "scenario_overrides": {"controller.preset": "levant"},
      "param": [{"key": "controller.gains.k_c", "dist": "uniform", "low": 0.5, "high": 2.0}]}, True),
    ({"trials": 2}, True),
    ({"repeats": 1, "grid": {"controller.gains.k_o": [1.0, 2.0]}}, True),
])
def test_the_k_c_warning_judges_what_the_trials_run(extra, warned):
    """The paper's printed preset has k_c = 0.01 ≤ 1 (a warning); a grid or a [[param]] that switches
    every trial to levant, or sets k_c > 1 in every trial, runs no such differentiator: no warning."""
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        sw.spec.from_dict({"scenario": "paper", **extra})
    k_c = [str(w.message) for w in got if "k_c" in str(w.message)]
    assert bool(k_c) == warned, k_c
    assert len(k_c) <= 1  # said once
