"""
A sweep of initial attitudes
============================

``so3control sweep`` draws trials from a spec; trial k depends only on (spec, k). Here 40 trials
of the paper's scenario for 3 s from initial errors up to 180° (the built-in
``paper_large_angles`` runs 10,000 for 20 s).
"""

import os
import tempfile
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import pyarrow.parquet as pq

from so3control.apps import sweep

warnings.simplefilter("ignore")
spec = sweep.loads("""
name = "gallery_sweep"
scenario = "paper"
trials = 40
seed = 1
[scenario_overrides]
"controller.preset" = "levant"
"simulation.dt" = 2e-3
"simulation.duration" = 3.0
"disturbance.0.onset" = 2.0
[[param]]
key = "initial.attitude"
dist = "bounded_angle"
max_deg = 180.0
[success]
max_final_error_deg = 1.0
""")
out = Path(tempfile.mkdtemp()) / "sweep"
summary = sweep.run(spec, out, workers=1, stream=open(os.devnull, "w"))
print(f"success rate {100 * summary['success_rate']:.1f} % of {summary['n_trials']} trials")
t = pq.read_table(out / "trials.parquet").to_pydict()
plt.figure(figsize=(6, 3.6))
plt.scatter(t["initial_error_deg"], t["settling_time"], s=12)
plt.xlabel("initial error angle [deg]")
plt.ylabel("settling time [s]")
plt.grid(alpha=0.3)
slowest = max(range(40), key=lambda k: t["settling_time"][k] or 0)
print("rerun the slowest:", sweep.rerun_command("SPEC.toml", slowest, "runs/sweep"))
