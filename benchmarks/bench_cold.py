"""First contact: `so3control compare standard` on an empty compile cache, against the same command warm.

    python benchmarks/bench_cold.py [--workers N]

Runs the command twice in fresh processes with ``SO3CONTROL_CACHE_DIR`` set to a new empty folder:
the first compiles every loop the suite needs (one per controller and actuator family), the
second loads them from disk. Prints both wall times and their ratio. Targets (issue 14): cold
≤ 60 s on 2 cores and ≤ 3× warm.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(cache: Path, out: Path, workers: int | None) -> float:
    env = dict(os.environ, SO3CONTROL_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "so3control.cli", "compare", "standard", "--out", str(out), "--no-progress"]
    if workers:
        cmd += ["--workers", str(workers)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):  # 1: some run of the suite diverged, which the suite expects
        sys.exit(f"compare failed ({p.returncode}):\n{p.stderr}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, help="compare's --workers (default: all cores)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        cache, out = Path(d) / "cache", Path(d) / "cmp"
        cold = timed(cache, out, args.workers)
        kernels = len(list((cache / "kernels").glob("*.py")))
        warm = timed(cache, out, args.workers)
    print(f"so3control compare standard, {os.cpu_count()} core(s), {kernels} compiled loops")
    print(f"cold (empty cache): {cold:7.1f} s   (target <= 60 s)")
    print(f"warm (on disk):     {warm:7.1f} s")
    print(f"ratio cold / warm:  {cold / warm:7.2f}   (target <= 3)")


if __name__ == "__main__":
    main()
