"""`so3control run` end to end against the C limit, timed in the same call.

    python benchmarks/bench_run.py [--format csv|parquet]

Times ``so3control run paper --no-plots --dt 1e-4`` (levant preset; the scenario's 1e-3 s log,
written) at T = 100 s and at T = 2 s, each a fresh process with the compiled kernel on disk, best of
five, and divides the 980,000 steps between them by the difference of the wall times: what a user
waits per step, start-up cancelled, log writing included. Against ``csmc single 20 1e-4``. Target
(issue 14): ≥ 0.8. (The difference is about a second: the 0.3 s of a 20 s run against 2 s, the
earlier design, moved by ±0.2 with the start-up's own jitter, a ratio anywhere in 0.5-1.1.)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _climit

LONG, SHORT = 100.0, 2.0  # [s] of simulated time


def wall(duration: float, fmt: str, repeat: int = 5) -> float:
    best = float("inf")
    with tempfile.TemporaryDirectory() as d:
        scen = Path(d) / "paper_levant.toml"
        text = subprocess.run([sys.executable, "-m", "so3control.cli", "show", "paper"], capture_output=True,
                              text=True, check=True).stdout
        scen.write_text(text.replace('preset = "paper"', 'preset = "levant"'))
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "so3control.cli", "run", str(scen), "--out", os.path.join(d, "o"),
                            "--no-plots", "--dt", "1e-4", "--duration", repr(duration), "--format", fmt],
                           check=True, capture_output=True)
            best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--format", default="csv", choices=("csv", "parquet"))
    args = ap.parse_args()
    wall(0.01, args.format, 1)  # the kernel on disk
    c_rate = _climit.single(20.0, 1e-4)
    long, short = wall(LONG, args.format), wall(SHORT, args.format)
    steps = round((LONG - SHORT) / 1e-4)
    rate = steps / (long - short)
    print(f"so3control run paper (levant) --dt 1e-4 --no-plots --format {args.format}: "
          f"T = {LONG:g} s in {long:.2f} s, T = {SHORT:g} s in {short:.2f} s")
    print(f"so3control run: {rate:12,.0f} steps/s ({steps:,} steps / difference)")
    print(f"C (csmc.c):     {c_rate:12,.0f} steps/s")
    print(f"ratio:          {rate / c_rate:12.2f}  (target >= 0.8)")


if __name__ == "__main__":
    main()
