"""The speed limit: the plain C closed loop of ``shared/limit`` (csmc.c), built and run here.

Every benchmark times so3control and this C build in the same call and prints their ratio (the
machine is shared: ratios, not absolute times). The C source is found in ``$SO3CONTROL_LIMIT_DIR``
or in ``shared/limit`` beside the checkout; it is built in a temporary directory with gcc -O2 and
sqrt for the ½ powers (as LLVM does), once per process.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from functools import lru_cache
from pathlib import Path


def source_dir() -> Path:
    env = os.environ.get("SO3CONTROL_LIMIT_DIR")
    here = Path(__file__).resolve().parents[1]
    for d in ([Path(env)] if env else []) + [here.parent / "shared" / "limit", here / "shared" / "limit"]:
        if (d / "csmc.c").exists():
            return d
    sys.exit("benchmark: the C reference csmc.c was not found; set SO3CONTROL_LIMIT_DIR to shared/limit")


@lru_cache(maxsize=1)
def build() -> Path:
    """A temporary directory with csmc, csmc_omp and their inputs."""
    work = Path(tempfile.mkdtemp(prefix="so3control-climit-"))
    src = source_dir()
    for name in ("csmc.c", "make_inputs.py"):
        shutil.copy(src / name, work / name)
    subprocess.run([sys.executable, "make_inputs.py"], cwd=work, check=True, capture_output=True)
    for exe, extra in (("csmc", []), ("csmc_omp", ["-fopenmp"])):
        subprocess.run(["gcc", "-O2", "-DSQRT_HALF", *extra, "-o", exe, "csmc.c", "-lm"], cwd=work, check=True)
    return work


def single(duration: float = 20.0, dt: float = 1e-4) -> float:
    """RK4 steps per second of the paper's closed loop, one core (median of 3, wall clock)."""
    work = build()
    out = subprocess.run([str(work / "csmc"), "single", repr(duration), repr(dt)], cwd=work, check=True,
                         capture_output=True, text=True, env=dict(os.environ, SCENARIO_BIN="scenario.bin")).stdout
    return float(re.search(r"-> (\d+) RK4 steps/s", out).group(1))


def batch(trials: int = 400, duration: float = 20.0, dt: float = 1e-3, threads: int | None = None) -> float:
    """Trial-steps per second of a batch of trials on every core (OpenMP; median of 3)."""
    work = build()
    env = dict(os.environ, SCENARIO_BIN="scenario.bin")
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    out = subprocess.run([str(work / "csmc_omp"), "batch", "trials_1000.bin", str(min(trials, 1000)),
                          repr(duration), repr(dt)], cwd=work, check=True, capture_output=True, text=True,
                         env=env).stdout
    return float(re.search(r"-> ([\d.e+]+) trial-steps/s", out).group(1))
