"""Throughput of a tuning study against a plain sweep of the same runs, both timed in this call.

    python benchmarks/bench_tune.py [--candidates 200] [--samples 16] [--workers N]

The study: the paper's scenario (levant preset, RK4 at dt = 1e-3 for 20 s = 20,000 steps a run,
controller in continuous time), its inertia ±10 % and disturbance amplitude drawn per sample, the
paper controller's k1, k_o, k_a, k_c free, objective the mean RMS error, ``--candidates``
candidates × ``--samples`` samples (TPE, batches of 8) on N local workers (default all cores), the
whole ``tune.run`` (Optuna, SQLite; no report). The baseline: ``sweep.run`` of the same number of
runs of the same scenario and draws, with k_o drawn per trial, on the same workers. Prints
candidate-runs per second of each, their ratio (the study's overhead: asking and telling, the
batches' barrier), and the study's wall time against the target of 3 minutes for 200 × 16.

The compiled loop is loaded first, so neither timing includes a compile.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings

STUDY = """
name = "bench"
seed = 0
samples = {samples}
scenario = "paper"
[scenario_overrides]
"simulation.dt" = 1e-3
"controller.preset" = "levant"
[controller]
type = "continuous_smc"
preset = "levant"
[[gain]]
name = "k1"
low = 0.5
high = 5.0
log = true
[[gain]]
name = "k_o"
low = 2.0
high = 30.0
log = true
[[gain]]
name = "k_a"
low = 1.0
high = 5.0
[[gain]]
name = "k_c"
low = 1.05
high = 5.0
[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.9
high = 1.1
[[param]]
key = "disturbance.0.amplitude"
dist = "uniform"
low = 0.05
high = 0.15
[[objective]]
metric = "rms_error_deg"
[search]
trials = {candidates}
batch = 8
[validation]
samples = 0
"""

SWEEP = """
name = "bench_sweep"
scenario = "paper"
trials = {trials}
[scenario_overrides]
"simulation.dt" = 1e-3
"controller.preset" = "levant"
[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.9
high = 1.1
[[param]]
key = "disturbance.0.amplitude"
dist = "uniform"
low = 0.05
high = 0.15
[[param]]
key = "controller.gains.k_o"
dist = "loguniform"
low = 2.0
high = 30.0
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=200)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default all cores)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from so3control.apps import sweep as sw
    from so3control.apps import tune

    workers = args.workers or sw.cpu_count()
    study = tune.loads(STUDY.format(samples=args.samples, candidates=args.candidates))
    n = args.candidates * args.samples
    sweep = sw.loads(SWEEP.format(trials=n))
    sw.load_kernels(sweep)  # the compiled loop, before either timing
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        s = sw.run(sweep, os.path.join(d, "sweep"), workers=workers, report=False, stream=open(os.devnull, "w"))
        sweep_wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = tune.run(study, os.path.join(d, "tune"), workers=workers, progress=False, outputs=False,
                     stream=open(os.devnull, "w"))
        tune_wall = time.perf_counter() - t0
    assert r["runs"] == n and s["n_trials"] == n
    rt, rs = n / tune_wall, n / sweep_wall
    print(f"paper scenario, 20 s at dt = 1e-3 (20,000 RK4 steps a run), {args.candidates} candidates x "
          f"{args.samples} samples = {n:,} runs on {workers} worker(s)")
    print(f"tune:  {rt:8.1f} candidate-runs/s  ({tune_wall:6.1f} s; target < 180 s for 200 x 16)")
    print(f"sweep: {rs:8.1f} trials/s          ({sweep_wall:6.1f} s)")
    print(f"ratio: {rt / rs:8.2f}  (tune against the plain sweep of the same runs)")


if __name__ == "__main__":
    main()
