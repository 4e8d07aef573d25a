"""`so3control run` end to end against the C limit, timed in the same call.

    python benchmarks/bench_run.py [--format csv|parquet]

Times ``so3control run paper --no-plots --dt 1e-4`` (levant preset; the scenario's 1e-3 s log,
written) at T = 20 s and at T = 2 s, each a fresh process with the compiled kernel on disk, and
divides the 180,000 steps between them by the difference of the wall times: what a user waits per
step, start-up cancelled, log writing included. Against ``csmc single 20 1e-4``. Target
(issue 9): ≥ 0.6.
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


def wall(duration: float, fmt: str, repeat: int = 3) -> float:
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
    long, short = wall(20.0, args.format), wall(2.0, args.format)
    rate = 180_000 / (long - short)
    print(f"so3control run paper (levant) --dt 1e-4 --no-plots --format {args.format}: "
          f"T = 20 s in {long:.2f} s, T = 2 s in {short:.2f} s")
    print(f"so3control run: {rate:12,.0f} steps/s (180,000 steps / difference)")
    print(f"C (csmc.c):     {c_rate:12,.0f} steps/s")
    print(f"ratio:          {rate / c_rate:12.2f}  (target >= 0.6)")


if __name__ == "__main__":
    main()
