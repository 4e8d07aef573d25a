"""Throughput of a sweep on every core against one core, both timed in this call.

    python benchmarks/bench_sweep.py [--trials 400] [--workers N] [--full]

Runs the built-in ``paper_large_angles`` sweep (the paper's scenario, levant preset, RK4 at
dt = 1e-3 for 20 s = 20,000 steps a trial, controller in continuous time, random initial attitude
up to 180°) cut to ``--trials`` trials (``--full``: all 10,000), twice into temporary directories:
once with N worker processes (default all cores) and once in this process alone, each the whole
``sweep.run`` (chunk files, the assembled table; no report). Prints RK4 trial-steps per second of
each and their ratio, then the OpenMP C batch of ``shared/limit`` (the same closed loop, 20 s at
dt = 1e-3, on every core) and the ratio to it. Target (issue 9): ≥ 0.85 of the C batch.

The one-core run comes first, so the compiled kernels are loaded (or compiled) before either
timing starts; the N-core run forks its workers from this process, so they import nothing.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings

import _climit


def timed_run(sweep, workers: int) -> dict:
    from so3control.apps import sweep as sw

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        s = sw.run(sweep, os.path.join(d, "out"), workers=workers, report=False, stream=open(os.devnull, "w"))
        s["wall"] = time.perf_counter() - t0
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=400, help="trials per timing (default 400)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default all cores)")
    ap.add_argument("--full", action="store_true", help="the full 10,000 trials (several minutes)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from so3control.apps import sweep as sw

    base = sw.load("paper_large_angles")
    sweep = base if args.full else base.replace(trials=args.trials)
    workers = args.workers or sw.cpu_count()
    sw.load_kernels(sweep)  # load the compiled kernels before timing
    one = timed_run(sweep, 1)
    many = timed_run(sweep, workers)
    r1 = one["steps"] / one["wall"]
    rn = many["steps"] / many["wall"]
    steps = one["steps"] // sweep.n_trials
    print(f"paper_large_angles: {sweep.n_trials:,} trials x {steps:,} RK4 steps (dt = 1e-3 s, 20 s, "
          f"continuous-time controller); success {100 * many['success_rate']:.1f} %")
    print(f"{workers} workers: {rn:12,.0f} trial-steps/s  ({many['wall']:.1f} s)")
    print(f"1 core:    {r1:12,.0f} trial-steps/s  ({one['wall']:.1f} s)")
    print(f"ratio:     {rn / r1:12.2f} x  (all cores against one)")
    c_rate = _climit.batch(trials=min(sweep.n_trials, 1000), duration=20.0, dt=1e-3)
    print(f"C (csmc_omp batch, {workers} threads): {c_rate:12,.0f} trial-steps/s")
    print(f"ratio to C: {rn / c_rate:11.2f}  (target >= 0.85)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
