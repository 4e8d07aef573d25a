"""The compiled loop and the same source run uncompiled (NUMBA_DISABLE_JIT=1) agree on the
transient, where the result does not yet depend on the sign function's round-off."""

import json
import os
import subprocess
import sys

import numpy as np

from so3control.loop.simulator import COLUMNS

SCRIPT = """
import json, warnings, numpy as np
warnings.simplefilter("ignore")
from so3control.loop import scenario as sc
s = sc.load("paper").with_overrides({"controller.preset": "levant"})
r = s.run(dt=1e-3, duration=0.5, log_interval=1e-2)
print(json.dumps(r.data.tolist()))
"""


def run(disable_jit):
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    return np.array(json.loads(p.stdout), dtype=float)


def test_compiled_and_interpreted_paths_agree_on_the_transient():
    compiled, interpreted = run(False), run(True)
    assert compiled.shape == interpreted.shape == (51, len(COLUMNS))
    assert np.allclose(compiled, interpreted, rtol=1e-9, atol=1e-12)
