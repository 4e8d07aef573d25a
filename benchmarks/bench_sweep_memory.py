"""Memory of a sweep against its number of trials, both measured in this call.

    python benchmarks/bench_sweep_memory.py [--small 500] [--factor 8]

Runs the built-in ``paper_large_angles`` sweep, shortened to 1 s a trial (1,000 RK4 steps) so that
many trials are quick, with N and factor·N trials, each in a fresh process, and prints the peak
resident memory of the main process and of its worker processes (``getrusage``) and their ratio.
Flat memory (issue 4): the ratio stays near 1 while the trials grow by ``factor``; only the result
table (a few hundred bytes a trial) grows.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = """
import json, os, resource, sys, tempfile, warnings
warnings.simplefilter("ignore")
from so3control.apps import sweep as sw
base = sw.load("paper_large_angles")
scenario = base.normalized()["scenario"]  # the scenario inline, overrides applied
scenario["simulation"]["duration"] = 1.0
s = base.replace(trials={trials}, scenario=scenario)
with tempfile.TemporaryDirectory() as d:
    out = sw.run(s, os.path.join(d, "out"), report=False, stream=open(os.devnull, "w"))
kb = lambda who: resource.getrusage(who).ru_maxrss
print(json.dumps({{"main": kb(resource.RUSAGE_SELF), "workers": kb(resource.RUSAGE_CHILDREN),
                   "trials": s.n_trials, "success": out["success_rate"]}}))
"""


def measure(trials: int) -> dict:
    p = subprocess.run([sys.executable, "-c", CHILD.format(trials=trials)], capture_output=True, text=True,
                       check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=500)
    ap.add_argument("--factor", type=int, default=8)
    args = ap.parse_args()
    a, b = measure(args.small), measure(args.small * args.factor)
    for r in (a, b):
        print(f"{r['trials']:7,d} trials: main {r['main'] / 1024:7.1f} MB peak, "
              f"largest worker {r['workers'] / 1024:7.1f} MB peak (success {100 * r['success']:.1f} %)")
    print(f"ratio for {args.factor}x the trials: main {b['main'] / a['main']:.3f}, "
          f"workers {b['workers'] / a['workers']:.3f}")


if __name__ == "__main__":
    main()
