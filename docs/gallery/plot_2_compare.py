"""
Compare controllers
===================

Three controllers on the paper's scenario, measured the same way (``so3control.apps.compare``): the
same table and figures as ``so3control compare SUITE --out DIR``, here 11 s at dt = 2e-3 s.
"""

import tempfile
import warnings
from pathlib import Path

import matplotlib.image as mpimg
import matplotlib.pyplot as plt

from so3control.apps import compare

warnings.simplefilter("ignore")
suite = compare.suite_from_dict({
    "name": "gallery",
    "controller": [{"label": "paper (levant)", "type": "continuous_smc", "preset": "levant"},
                   {"type": "geometric_pd"}, {"type": "super_twisting"}],
    "scenario": [{"name": "paper", "overrides": {"simulation.duration": 11.0, "simulation.dt": 2e-3}}],
}, Path("."), "gallery")
out = Path(tempfile.mkdtemp()) / "compare"
rows = compare.run_suite(suite, out, progress=False, workers=1)
for r in rows:
    print(f"{r['controller']:16s} settling {r['settling_time']:.3g} s, RMS error {r['rms_error_deg']:.3g}°, "
          f"peak after the onset {r['peak_error_after_onset_deg']:.3g}°")
print("written:", ", ".join(sorted(p.name for p in out.iterdir())))

plt.figure(figsize=(7, 3.8))
plt.imshow(mpimg.imread(out / "paper_error.png"))
plt.axis("off")
