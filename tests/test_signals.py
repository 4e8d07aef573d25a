"""Signals: SIGTERM and SIGHUP stop a command as Ctrl-C does (exit 128 + N, no temporary file left,
the folder not marked complete), a rerun clears what a kill -9 left, and a sweep's parent honours
Ctrl-C at once while it compiles the loop before forking."""

import json
import os
import signal
import subprocess
import textwrap
import time

import pytest

from tests import _specs
from tests._specs import CLI, wait_for

SWEEP = _specs.sweep(8)


def start(argv, **env):
    # a shell's background job inherits SIGINT ignored, and Python keeps an ignored SIGINT: give
    # the child the default dispositions, as on a terminal
    def defaults():
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)

    return subprocess.Popen(CLI + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **env}, preexec_fn=defaults)


def temporaries(out):
    return sorted(p.name for p in out.rglob("*") if p.name.endswith((".tmp", ".part")))


def run_until_the_log_is_written(out):
    proc = start(["run", "paper", "--out", str(out), "--duration", "60", "--no-plots"])
    wait_for(lambda: any(out.glob(".timeseries.csv.*.tmp")) and (out / "manifest.json").exists(), proc)
    time.sleep(0.5)  # inside the loop, writing the log
    return proc


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_signal_during_run_is_handled_as_ctrl_c(tmp_path, sig, code):
    out = tmp_path / "o"
    proc = run_until_the_log_is_written(out)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("so3control: ")
    assert temporaries(out) == []
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


def test_a_rerun_clears_what_a_kill_9_left(tmp_path, capsys):
    out = tmp_path / "o"
    proc = run_until_the_log_is_written(out)
    proc.kill()
    proc.communicate()
    left = temporaries(out)
    assert left and left[0].startswith(".timeseries.csv.")
    (out / ".metrics.json.99999.part").write_text("half")  # as an atomic write's, killed
    from so3control.cli import main

    assert main(["run", "paper", "--out", str(out), "--duration", "0.05", "--dt", "1e-3", "--no-plots"]) == 0
    assert "holds an incomplete `run`" in capsys.readouterr().err
    assert temporaries(out) == []
    assert json.loads((out / "manifest.json").read_text())["complete"] is True


def test_ctrl_c_while_a_sweep_compiles_before_forking_stops_it_at_once(tmp_path):
    # an empty compile cache: the parent compiles the loop (seconds in LLVM) before it forks
    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "sw"
    proc = start(["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-plots"],
                 SO3CONTROL_CACHE_DIR=str(tmp_path / "cache"))
    while not (line := proc.stderr.readline()).startswith("sweep tiny"):
        assert line, proc.communicate()
    time.sleep(0.5)  # compiling
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    first = proc.stderr.readline()
    elapsed = time.monotonic() - t0  # to its answer; the interpreter's exit takes a second more
    _, err = proc.communicate(timeout=120)
    err = first + err
    assert proc.returncode == 130, err  # it could be 1: the Ctrl-C lost in LLVM's callback, then a traceback
    assert elapsed < 5.0, f"{elapsed:.1f} s after Ctrl-C"  # the compile it interrupts takes 15-30 s
    assert "Traceback" not in err and "interrupted" in err
    assert not list((out / "chunks").glob("trials-*")) and temporaries(out) == []


def test_ctrl_c_inside_a_callback_from_c_is_not_lost(tmp_path, monkeypatch):
    # numba's compile runs in LLVM, which calls back into Python (llvmlite's object cache): a
    # KeyboardInterrupt raised in such a callback is printed and dropped by ctypes, and the compile
    # went on (then failed with a traceback). Modelled without a compile: libc's qsort calling a
    # Python comparison for 3 s, Ctrl-C sent 0.3 s into it.
    import ctypes
    import ctypes.util
    import threading

    from so3control.apps.sweep import runner
    from so3control.cli import main

    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    compare = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))

    def slow_compare(a, b):
        time.sleep(0.005)
        return a[0] - b[0]

    callback = compare(slow_compare)

    def load_in_c(sweep):
        threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
        values = (ctypes.c_int * 100)(*range(100, 0, -1))
        libc.qsort(values, len(values), ctypes.sizeof(ctypes.c_int), callback)

    monkeypatch.setattr(runner, "load_kernels", load_in_c)
    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "sw"
    code = main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-plots"])
    assert code == 130  # it was 0: the Ctrl-C lost, the sweep run to its end
    assert not list((out / "chunks").glob("trials-*"))


def test_sweep_trial_clears_its_own_temporaries_only(tmp_path):
    # `sweep --trial` writes into any folder: a killed rerun's temporaries go, a user's look-alike stays
    from so3control.cli import main

    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "t"
    (out / "sub").mkdir(parents=True)
    for name in (".trial.parquet.99999.part", ".timeseries.csv.99999.tmp", ".notes.txt.12.tmp", "sub/.a.png.7.part"):
        (out / name).write_text("half")
    assert main(["sweep", str(spec), "--trial", "2", "--out", str(out), "--no-plots"]) == 0
    assert sorted(temporaries(out)) == [".a.png.7.part", ".notes.txt.12.tmp"]
