"""
Tune for a Crazyflie-sized vehicle
==================================

The built-in ``crazyflie_attitude`` spec (X mixer with the Crazyflie's rotor limits and motor lag,
500 Hz, gyro noise, the inertia ±20 %) with a tiny budget: 6 candidates on 2 samples each (the
validation keeps the spec's fresh samples). ``so3control tune crazyflie_attitude --out DIR`` runs its full budget.
"""

import tempfile
import warnings
from pathlib import Path

from so3control._files import builtin_text
from so3control.apps import tune

warnings.simplefilter("ignore")
text = builtin_text("so3control.tunes", "crazyflie_attitude", "tuning spec")
text = text.replace("samples = 12", "samples = 2")
spec = tune.loads(text).with_trials(6)
out = Path(tempfile.mkdtemp()) / "tune"
summary = tune.run(spec, out, workers=1, progress=False)
for line in summary["lines"]:
    print(line)
print((out / "best.toml").read_text().split("[controller]")[0][:600])
