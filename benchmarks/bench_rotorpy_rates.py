"""Reference rates of SE3's moving R_d: differential flatness against a filtered finite difference.

    python benchmarks/bench_rotorpy_rates.py [--duration 6] [--flights circle,circle_wind]

Flies built-in flights (default the circle: radius 1 m, 0.2 Hz, 500 Hz control, without
aerodynamics, and the same circle with the aerodynamics on in gusty wind) with the levant preset
on the Crazyflie and the hummingbird, once per source of
Ω_d, dΩ_d, d²Ω_d (``so3control.apps.rotorpy``: ``flatness``, ``difference`` with several low-pass time
constants, ``zero``), and prints the attitude error against SE3's R_d (RMS and peak after the
start-up) and the position error RMS. SE3Control itself is the baseline row. The numbers in the
docstring of ``so3control.apps.rotorpy`` come from this script.
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

VARIANTS = [("flatness", 0.0), ("difference", 0.0), ("difference", 0.002), ("difference", 0.005),
            ("difference", 0.02), ("zero", 0.0)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--flights", default="circle,circle_wind")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from so3control.apps import flight as F

    print(f"{'flight':12s} {'vehicle':12s} {'rates':22s} {'status':8s} {'att RMS [deg]':>14s} {'att peak [deg]':>15s} "
          f"{'pos RMS [mm]':>13s}")
    for flight, vehicle in [(f, v) for f in args.flights.split(",") for v in ("crazyflie", "hummingbird")]:
        base = F.load(flight).with_changes(vehicle=vehicle, duration=args.duration)
        rows = [("se3 (SE3Control)", F.fly(base, "se3"))]
        for rates, tau in VARIANTS:
            spec = dataclasses.replace(base.controllers[0], label=rates, type="continuous_smc", preset="levant",
                                       gains={}, rates=rates, filter_tau=tau)
            res = F.fly(dataclasses.replace(base, controllers=[spec]), spec.label)
            name = rates if rates != "difference" else f"difference tau={tau:g} s"
            rows.append((name, res))
        for name, res in rows:
            m = res.metrics
            print(f"{flight:12s} {vehicle:12s} {name:22s} {res.status[:8]:8s} {m['attitude_rms_deg']:14.3g} "
                  f"{m['attitude_peak_deg']:15.3g} {m['position_rms_mm']:13.3g}", flush=True)


if __name__ == "__main__":
    main()
