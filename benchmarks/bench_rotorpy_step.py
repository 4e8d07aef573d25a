"""The RotorPy adapter's own cost per control step against RotorPy's SE3Control step, timed in the same call.

    python benchmarks/bench_rotorpy_step.py [--steps 3000]

Calls ``SE3Control.update`` and ``so3control.apps.rotorpy.SO3AttitudeControl.update`` (the paper's law,
levant preset, flatness rates, aerodynamics off) on the Crazyflie along RotorPy's circle, at 500 Hz,
with the trajectory's own cost measured apart and taken off both. The adapter runs SE3Control's
position loop itself (the same equations, compiled: ``rotorpy.position_loop_t``) and then its
attitude law in place of SE3's, so what a user pays for swapping SE3Control for the adapter is the
adapter's step against SE3Control's. Target (issue 14): the adapter's cost beyond SE3Control's step
within 10 % of that step, i.e. the ratio of the two steps ≤ 1.10.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def per_call(fn, steps: int) -> float:
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for k in range(steps):
            fn(k * 0.002)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.crazyflie_params import quad_params

    from so3control.apps.rotorpy import SO3AttitudeControl

    traj = ThreeDCircularTraj(radius=np.array([1.0, 1.0, 0.0]), freq=np.array([0.2, 0.2, 0.0]))
    hover = np.sqrt(quad_params["mass"] * 9.81 / 4 / quad_params["k_eta"])
    state = {"x": np.array([1.0, 0.0, 0.0]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
             "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
    se3 = SE3Control(quad_params)
    ours = SO3AttitudeControl(quad_params, "continuous_smc", "levant", aero=False)
    ours.update(0.0, state, traj.update(0.0))  # compiled, loaded
    ours.reset()
    t_traj = per_call(traj.update, args.steps)
    t_se3 = per_call(lambda t: se3.update(t, state, traj.update(t)), args.steps) - t_traj
    t_ours = per_call(lambda t: ours.update(t, state, traj.update(t)), args.steps) - t_traj
    print(f"SE3Control.update:           {1e6 * t_se3:8.1f} µs per step")
    print(f"SO3AttitudeControl.update:   {1e6 * t_ours:8.1f} µs per step (SE3's position loop and the law)")
    print(f"beyond SE3Control's step:    {1e6 * (t_ours - t_se3):8.1f} µs per step")
    print(f"ratio adapter / SE3Control:  {t_ours / t_se3:8.2f}   (target <= 1.10)")


if __name__ == "__main__":
    main()
