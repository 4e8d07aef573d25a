"""Speed of the compiled loop against the C limit, timed in the same call.

    python benchmarks/bench_core.py [--repeat 3] [--python-steps 2000]

1. A single run through the Python API: the paper's scenario, levant preset, RK4 at dt = 1e-4 for
   20 s (200,000 steps, controller in continuous time), the default 1e-3 s log, in steps per second
   (best of --repeat), against ``csmc single 20 1e-4`` (shared/limit). Target (issue 9): ≥ 0.85.
2. A user's controller (examples/my_pd.py, Lee's PD written in the user's own file) against the
   built-in geometric PD it mirrors, on the same scenario. Target: within 5 %.
3. The same source uncompiled (NUMBA_DISABLE_JIT=1; a shorter run), and the first call of a fresh
   process that finds the compiled kernel on disk (target < 1 s for a loaded combination).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import _climit

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_pd.py"
TIMED = """
import json, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
from so3control.loop import scenario as sc
s = sc.load("paper").with_overrides({overrides!r})
t1 = time.perf_counter()
r = s.run(duration={duration})
t2 = time.perf_counter()
best = float("inf")
for _ in range({repeat}):
    a = time.perf_counter()
    r = s.run(duration={duration})
    best = min(best, time.perf_counter() - a)
print(json.dumps({{"import": t1 - t0, "first_call": t2 - t1, "best": best, "steps": r.info["steps"],
                  "status": r.message}}))
"""
LEVANT = {"controller.preset": "levant"}


def timed(overrides: dict, duration: float, repeat: int, disable_jit: bool = False) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    code = TIMED.format(overrides=overrides, duration=duration, repeat=repeat)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["rate"] = out["steps"] / out["best"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--python-steps", type=int, default=2000, help="steps of the uncompiled run")
    args = ap.parse_args()
    pd = {"controller.type": "geometric_pd", "controller.preset": None}
    mine = {"controller.type": f"{EXAMPLE}:MyPD", "controller.preset": None}
    for o in (LEVANT, pd, mine):
        timed(o, 0.01, 1)  # make sure every kernel is on disk
    c_rate = _climit.single(20.0, 1e-4)
    fast = timed(LEVANT, 20.0, args.repeat)
    c_rate = max(c_rate, _climit.single(20.0, 1e-4))  # the C build's best, before and after
    builtin, user = timed(pd, 20.0, args.repeat), timed(mine, 20.0, args.repeat)
    builtin2, user2 = timed(pd, 20.0, args.repeat), timed(mine, 20.0, args.repeat)
    b_rate, u_rate = max(builtin["rate"], builtin2["rate"]), max(user["rate"], user2["rate"])
    slow = timed(LEVANT, args.python_steps * 1e-4, 1, disable_jit=True)
    print(f"paper scenario, levant, RK4, dt = 1e-4 s, 20 s, 1e-3 s log, Python API ({fast['status']})")
    print(f"so3control:   {fast['rate']:12,.0f} steps/s  (best of {args.repeat})")
    print(f"C (csmc.c):   {c_rate:12,.0f} steps/s")
    print(f"ratio:        {fast['rate'] / c_rate:12.2f}  (target >= 0.85)")
    print(f"user PD (examples/my_pd.py): {u_rate:12,.0f} steps/s; built-in geometric_pd {b_rate:12,.0f}; "
          f"ratio {u_rate / b_rate:.3f} (target within 5 %)")
    print(f"uncompiled (same source): {slow['rate']:10,.0f} steps/s; "
          f"compiled/uncompiled {fast['rate'] / slow['rate']:,.0f} x")
    print(f"fresh process, kernel on disk: import {fast['import']:.2f} s, first call {fast['first_call']:.2f} s "
          f"(target < 1 s)")


if __name__ == "__main__":
    main()
