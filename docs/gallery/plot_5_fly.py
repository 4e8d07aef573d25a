"""
Fly RotorPy's quadrotor
=======================

The paper's law as the attitude loop of RotorPy's quadrotor, against RotorPy's own SE3Control, on
the built-in ``circle`` flight, here 3 s (``so3control fly circle --compare --out DIR``).
"""

import warnings

import matplotlib.pyplot as plt
import numpy as np

from so3control.apps import flight

warnings.simplefilter("ignore")
fl = flight.load("circle").with_changes(duration=3.0)
fig, ax = plt.subplots(figsize=(7, 3.6))
for label in ("se3", "levant"):
    res = flight.fly(fl, label)
    print(f"{label:7s} position RMS {res.metrics['position_rms_mm']:.3g} mm, "
          f"attitude RMS {res.metrics['attitude_rms_deg']:.3g}°")
    ax.semilogy(res.t, np.maximum(1e3 * res.column("position_error_m"), 1e-6), label=label)
ax.set_xlabel("t [s]")
ax.set_ylabel("|x − x_ref| [mm]")
ax.legend()
ax.grid(alpha=0.3, which="both")
