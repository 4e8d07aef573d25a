"""
Reproduce the paper
===================

The paper's scenario (J = diag(0.1, 0.1, 0.15) kg·m², the 38.2° step, d = 0.1 sin(πt) N·m from
t = 10 s) with the printed gains (``paper``) and Levant's (``levant``). Here 13 s at dt = 1e-3 s
to keep the build short; ``so3control reproduce`` runs the full 20 s at 1e-4 s and tests the four
claims.
"""

import warnings

import matplotlib.pyplot as plt

from so3control.apps import plotting
from so3control.loop import scenario as sc

warnings.simplefilter("ignore")  # the printed preset's k_c ≤ 1 and (35)'s projection are the point
runs = {}
for preset in ("paper", "levant"):
    scen = sc.load("paper").with_overrides({"controller.preset": preset, "simulation.duration": 13.0,
                                            "simulation.dt": 1e-3})
    runs[preset] = scen.run()
    lm = runs[preset].loop_metrics
    print(f"{preset:7s} settling {lm['settling_time']:.3g} s, peak error after the onset "
          f"{lm['peak_error_after_onset_deg']:.3g}°")

fig, ax = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
plotting.plot_overlay(runs, ax=ax[0], title="attitude error angle: printed gains against Levant's")
plotting.plot_paper_figure(runs["levant"], 4, ax=ax[1:], title="levant")  # Fig. 4: one panel per axis
plt.tight_layout()
