"""numba's on-disk cache: a second process reuses the compiled loop, an edit of the equations in
a component's module (components/controllers/continuous_smc.py) is never served stale, and an edit
of a module the run does not use (components/controllers/geometric_pd.py) recompiles nothing."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import so3control

SCRIPT = """
import json, sys, time, warnings
warnings.simplefilter("ignore")
from so3control.loop import scenario as sc
s = sc.load("paper").with_overrides({"controller.preset": "levant"})
t0 = time.perf_counter()
r = s.run(dt=1e-3, duration=1.0, log_interval=1.0)
first = time.perf_counter() - t0
st = sys.modules[r.info["kernel"]].run_chunk.stats
print(json.dumps({"tau": r.tau[-1].tolist(), "hits": sum(st.cache_hits.values()),
                  "misses": sum(st.cache_misses.values()), "file": so3control_file(), "first": first}))
"""


def run(src: Path, cache: Path) -> dict:
    env = dict(os.environ, SO3CONTROL_CACHE_DIR=str(cache), PYTHONPATH=str(src), NUMBA_DISABLE_JIT="0")
    code = "def so3control_file():\n    import so3control; return so3control.__file__\n" + SCRIPT
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_second_process_hits_the_cache_and_edits_invalidate_it(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(Path(so3control.__file__).parent, src / "so3control",
                    ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = run(src, cache)
    assert first["file"].startswith(str(src))
    assert first["misses"] >= 1 and first["hits"] == 0
    second = run(src, cache)
    assert second["hits"] >= 1 and second["misses"] == 0
    assert second["tau"] == first["tau"]
    assert second["first"] < 3.0  # loaded, not compiled (a cold compile takes several seconds)
    # an edit of a controller this run does not use: its kernel is loaded as it was
    g = src / "so3control" / "components" / "controllers" / "geometric_pd.py"
    g.write_text(g.read_text() + "\n# an edit\n")
    unrelated = run(src, cache)
    assert unrelated["hits"] >= 1 and unrelated["misses"] == 0
    # edit an equation in the controller's module (not the loop's): halve the torque it returns
    f = src / "so3control" / "components" / "controllers" / "continuous_smc.py"
    text = f.read_text()
    assert text.count("    return tau\n") == 1
    f.write_text(text.replace("    return tau\n", "    return _la.scale(0.5, tau)\n"))
    third = run(src, cache)
    assert third["misses"] >= 1 and third["hits"] == 0
    assert third["tau"] != first["tau"]


HEAL = """
import json, sys, warnings
from so3control.loop import scenario as sc
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    s = sc.load("paper").with_overrides({"controller.type": "geometric_pd", "controller.preset": None,
                                         "disturbance": []})
    r = s.run(dt=1e-3, duration=0.2, log_interval=0.2)
st = sys.modules[r.info["kernel"]].run_chunk.stats
ours = [str(x.message) for x in w if "compile" in str(x.message) or "kernel" in str(x.message)]
print(json.dumps({"tau": r.tau[-1].tolist(), "kernel": sys.modules[r.info["kernel"]].__file__,
                  "misses": sum(st.cache_misses.values()), "hits": sum(st.cache_hits.values()), "warnings": ours}))
"""


def heal_run(cache: Path) -> dict:
    env = dict(os.environ, SO3CONTROL_CACHE_DIR=str(cache), NUMBA_DISABLE_JIT="0")
    p = subprocess.run([sys.executable, "-c", HEAL], capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_damaged_cache_heals_with_one_warning_and_the_same_result(tmp_path):
    """Each kind of damage in turn: the kernel file truncated, the loop's compiled data truncated,
    its index garbage, its index emptied. Each next run warns in one line, recompiles what was
    damaged and gives the same torque; a run after the last loads from disk without a warning."""
    cache = tmp_path / "cache"
    first = heal_run(cache)
    assert first["warnings"] == [] and first["misses"] >= 1
    kernel = Path(first["kernel"])
    kernel.write_text(kernel.read_text()[:200])
    run = heal_run(cache)
    assert run["tau"] == first["tau"] and len(run["warnings"]) == 1 and "was damaged" in run["warnings"][0]

    def loop_file(pattern):
        (path,) = (kernel.parent / "__pycache__").glob(f"{kernel.stem}.run_chunk-*.{pattern}")
        return path

    damages = [("*.nbc", lambda b: b[:50]), ("nbi", lambda b: b"\x80\x04garbage" * 10), ("nbi", lambda b: b"")]
    for pattern, damage in damages:
        path = loop_file(pattern)
        path.write_bytes(damage(path.read_bytes()))
        run = heal_run(cache)
        assert run["tau"] == first["tau"], path
        assert len(run["warnings"]) == 1 and "unreadable" in run["warnings"][0], (path, run["warnings"])
    last = heal_run(cache)
    assert last["tau"] == first["tau"] and last["warnings"] == []
    assert last["hits"] >= 1 and last["misses"] == 0


def test_a_user_file_whose_name_is_not_an_identifier_gives_a_valid_kernel(tmp_path):
    import shutil as sh

    import numpy as np

    from so3control.loop import scenario as sc

    example = Path(__file__).resolve().parents[1] / "examples" / "my_pd.py"
    for stem in ("my-pd", "class"):
        target = tmp_path / stem / f"{stem}.py"
        target.parent.mkdir()
        sh.copy(example, target)
        s = sc.load("paper").with_overrides({"controller.type": f"{target}:MyPD", "controller.preset": None,
                                             "disturbance": []})
        r = s.run(dt=1e-3, duration=0.1, log_interval=0.1)
        assert r.success and np.isfinite(r.tau).all()


PRIME = """
import json, sys, warnings
warnings.simplefilter("ignore")
from numba.core import event
from so3control.loop import scenario as sc
compiled = []

class Listener(event.Listener):
    def on_start(self, e):
        d = e.data.get("dispatcher")
        if d is not None:
            compiled.append(d.py_func.__module__ + "." + d.py_func.__qualname__)

    def on_end(self, e):
        pass

s = sc.load("paper").with_overrides({"controller.type": "geometric_pd", "controller.preset": None})
shares = int(sys.argv[1])
for i in range(shares):
    assert s.run(prime=(i, shares)) is None
event.register("numba:compile", Listener())
s.run(dt=1e-3, duration=0.1)
print(json.dumps(sorted(set(compiled))))
"""
SHARED_MODULES = ("so3control.loop._loop_parts", "so3control.components.actuators", "so3control.components.references",
                  "so3control.components.disturbances", "so3control.components.plant", "so3control.components.monitor")


def test_priming_compiles_what_every_loop_shares(tmp_path):
    """simulate(prime=(i, n)) compiles the shared functions for the loop's own types: a kernel
    compiled after both shares compiles none of them again (without priming it compiles them)."""

    def compiled_by_the_run(shares: int) -> list[str]:
        env = dict(os.environ, SO3CONTROL_CACHE_DIR=str(tmp_path / f"cache{shares}"), NUMBA_DISABLE_JIT="0")
        p = subprocess.run([sys.executable, "-c", PRIME, str(shares)], capture_output=True, text=True, env=env,
                           timeout=900)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout.strip().splitlines()[-1])

    def shared(names):
        return [n for n in names if n.startswith(SHARED_MODULES)]

    unprimed = compiled_by_the_run(0)
    assert {"so3control.loop._loop_parts.log_row", "so3control.components.actuators.builtin_applied",
            "so3control.components.references.attitude_law"} <= set(shared(unprimed))
    assert shared(compiled_by_the_run(2)) == []


def test_a_cold_compile_says_so_once_and_a_warm_run_says_nothing(tmp_path):
    """Issue 25: a cold ``reproduce`` said nothing for 43 s while it compiled. The line comes only
    when the loop is not in the compile cache: a later process that loads it from there prints none."""
    src = Path(so3control.__file__).resolve().parents[1]
    env = dict(os.environ, SO3CONTROL_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(src), NUMBA_DISABLE_JIT="0")
    code = "import sys; from so3control.cli import main; sys.exit(main(sys.argv[1:]))"

    def errors(out):
        argv = ["run", "step_torque", "--duration", "0.01", "--no-plots", "--out", str(tmp_path / out)]
        p = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env, timeout=900)
        assert p.returncode == 0, p.stderr
        return [x for x in p.stderr.splitlines() if "compiling" in x]

    cold = errors("cold")
    assert len(cold) == 1 and cold[0].startswith("so3control: compiling the loop of continuous_smc.law"), cold
    assert "(once" in cold[0], cold
    assert errors("warm") == []


def test_the_time_left_counts_the_runs_not_the_compile():
    """Issue 25: a cold ``compare`` showed "ETA 1:28:48" while it compiled: the time left is from
    the runs that ran (seconds given), not from a run that compiled its loop (None)."""
    import io

    from so3control.apps.progress import Progress

    stream = io.StringIO()
    bar = Progress(10, stream=stream, line_interval=0.0, unit="runs", workers=2)
    bar.advance(1, 1000, None)  # compiled: no time left can be said yet
    assert "ETA" not in stream.getvalue()
    bar.advance(1, 1000, 4.0)
    bar.close()
    assert "ETA 00:16" in stream.getvalue(), stream.getvalue()  # 8 runs left × 4 s / 2 workers


def test_the_compiling_line_is_a_line_of_its_own_below_a_bar():
    """A loop compiled while compare's bar is drawn: its line starts a line, not the bar's tail."""
    import io

    from so3control.apps.progress import Progress, note

    stream = io.StringIO()
    note("alone", stream)
    bar = Progress(2, stream=stream, line_interval=0.0, workers=1)
    note("compiling", stream)
    bar.close()
    note("after", stream)
    assert stream.getvalue().startswith("alone\n")
    assert "]\ncompiling\n" in stream.getvalue() and stream.getvalue().endswith("\nafter\n"), stream.getvalue()
