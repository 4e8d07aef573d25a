"""
Write your own controller
=========================

``examples/my_pd.py`` is Lee's geometric PD written as a user would: a compiled law, a gains
dataclass, a class. A scenario names it as ``type = "examples/my_pd.py:MyPD"``; here it flies the
paper's scenario for 12 s beside the built-in geometric PD.

.. literalinclude:: /../examples/my_pd.py
   :caption: examples/my_pd.py
   :language: python
"""

import warnings
from pathlib import Path

import matplotlib.pyplot as plt

from so3control.apps import plotting
from so3control.loop import scenario as sc

warnings.simplefilter("ignore")
try:
    here = Path(__file__).resolve().parent
except NameError:  # sphinx-gallery runs the example from the docs folder
    here = Path.cwd()
my_pd = next(p for p in (here / "../../examples/my_pd.py", here / "../examples/my_pd.py") if p.exists()).resolve()
base = sc.load("paper").with_overrides({"simulation.duration": 12.0, "simulation.dt": 1e-3})
runs = {}
for label, kind in (("geometric_pd (built in)", "geometric_pd"), ("MyPD (examples/my_pd.py)", f"{my_pd}:MyPD")):
    runs[label] = base.with_overrides({"controller.type": kind, "controller.preset": None}).run()
    print(f"{label:26s} peak after the onset {runs[label].loop_metrics['peak_error_after_onset_deg']:.4f}°")
# constrained layout keeps the legend (beside the axes) and the labels inside the figure
fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
plotting.plot_overlay(runs, ax=ax, title="the same law, twice")
