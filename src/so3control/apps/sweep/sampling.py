"""Trial k of a sweep: its seed, its drawn values and the scenario it runs.

Trial k draws everything from ``numpy.random.default_rng(seed_k)`` with
``seed_k = SeedSequence(seed, spawn_key=(k,))`` reduced to 63 bits, so a trial depends only on
(spec, k). The functions take the ``Sweep`` (``spec.Sweep``) as their first argument and read only
its fields; ``Sweep.draw`` and ``Sweep.prepare`` call them.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from so3control.exceptions import InputError
from so3control.geometry.so3 import exp, rotation_angle
from so3control.validate import is_rigid_body

AXES = ("x", "y", "z")
GRID_ANGLE_KEY = "initial.angle_deg"
# Per-axis scales of an inertia can draw moments no rigid body has (J_z > J_x + J_y: 7 of
# robustness_grid's 120 trials); such scales are drawn again, at most this many times in all.
MAX_J_DRAWS = 1000


def trial_seed(seed: int, k: int) -> int:
    """The seed of trial k's generator: SeedSequence(seed, spawn_key=(k,)), 63 bits."""
    state = np.random.SeedSequence(seed, spawn_key=(int(k),)).generate_state(2, np.uint32)
    return int((int(state[0]) << 32 | int(state[1])) & (2**63 - 1))


def grid_point(grid, point: int) -> tuple:
    """Values of grid point ``point`` (first key varies slowest)."""
    sizes = [len(v) for _, v in grid]
    idx = []
    for n in reversed(sizes):
        point, i = divmod(point, n)
        idx.append(i)
    return tuple(v[i] for (_, v), i in zip(grid, reversed(idx)))


def random_axis(rng) -> np.ndarray:
    """A unit vector uniform on the sphere."""
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _uniform_so3(rng) -> tuple[float, np.ndarray]:
    """(angle [rad], axis) of a Haar-uniform rotation: a uniform unit quaternion, w ≥ 0."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    if q[0] < 0.0:
        q = -q
    vn = float(np.linalg.norm(q[1:]))
    angle = 2.0 * math.atan2(vn, q[0])
    axis = q[1:] / vn if vn > 0.0 else np.array([1.0, 0.0, 0.0])
    return angle, axis


def scaled_inertia(J, J_scale) -> np.ndarray:
    """S^½ J S^½ with S = diag(J_scale): a diagonal J has its entries scaled by J_scale."""
    s = np.sqrt(np.asarray(J_scale, float))
    return s[:, None] * np.asarray(J, float) * s[None, :]


def draw(sweep, k: int):
    """Trial k's sampled values: (columns, scenario overrides, attitude draw, Omega0, J scales)."""
    if not 0 <= k < sweep.n_trials:
        raise InputError(f"trial {k} does not exist: this sweep has trials 0 .. {sweep.n_trials - 1}")
    seed_k = trial_seed(sweep.seed, k)
    rng = np.random.default_rng(seed_k)
    cols: dict = {"trial": int(k), "seed": seed_k}
    overrides: dict = {}
    attitude = None  # (angle [rad], axis, relative_to)
    Omega0 = None
    J_scale = None
    if sweep.grid:
        point, rep = divmod(k, sweep.repeats)
        cols["grid_point"], cols["repeat"] = point, rep
        values = grid_point(sweep.grid, point)
        for (key, _), v in zip(sweep.grid, values):
            if key == GRID_ANGLE_KEY:
                axis = random_axis(rng)
                attitude = (math.radians(v), axis, "reference")
                cols[GRID_ANGLE_KEY] = float(v)
                cols.update({f"initial.axis_{a}": float(x) for a, x in zip(AXES, axis)})
            else:
                overrides[key] = cols[key] = v
    for p in sweep.params:
        a = p.args
        if p.key == "initial.attitude":
            if p.dist == "uniform_so3":
                angle, axis = _uniform_so3(rng)
            else:
                angle = math.radians(rng.uniform(a["min_deg"], a["max_deg"]))
                axis = random_axis(rng)
            attitude = (angle, axis, a["relative_to"])
            cols["initial.angle_deg"] = math.degrees(angle)
            cols.update({f"initial.axis_{ax}": float(x) for ax, x in zip(AXES, axis)})
        elif p.key == "initial.Omega":
            if p.dist == "normal":
                mean = sweep.base.Omega0 if a["mean"] is None else np.asarray(a["mean"], float)
                Omega0 = mean + np.asarray(a["std"], float) * rng.standard_normal(3)
            else:
                Omega0 = rng.uniform(np.asarray(a["low"], float), np.asarray(a["high"], float), 3)
            cols.update({f"initial.Omega_{ax}": float(x) for ax, x in zip(AXES, Omega0)})
        elif p.key == "plant.J":
            for _ in range(MAX_J_DRAWS):  # the last draw, if still no body, is refused by the run
                J_scale = rng.uniform(a["low"], a["high"], 3)
                if is_rigid_body(np.linalg.eigvalsh(scaled_inertia(sweep.base.J, J_scale))):
                    break
            cols.update({f"plant.J_scale_{ax}": float(x) for ax, x in zip(AXES, J_scale)})
        else:
            n = 3 if a.get("per_axis") else None
            if p.dist == "uniform":
                v = rng.uniform(a["low"], a["high"], n)
            elif p.dist == "loguniform":
                v = np.exp(rng.uniform(math.log(a["low"]), math.log(a["high"]), n))
            elif p.dist == "normal":
                v = a["mean"] + a["std"] * rng.standard_normal(n)
            elif p.dist == "random_seed":
                v = int(rng.integers(0, 2**31 - 1))
            else:  # choice
                v = a["values"][int(rng.integers(len(a["values"])))]
            if isinstance(v, int):
                overrides[p.key] = cols[p.key] = v
            elif n:
                overrides[p.key] = [float(x) for x in v]
                cols.update({f"{p.key}_{ax}": float(x) for ax, x in zip(AXES, v)})
            else:
                overrides[p.key] = v if isinstance(v, str) else float(v)
                cols[p.key] = overrides[p.key]
    return cols, overrides, attitude, Omega0, J_scale


def prepare(sweep, k: int):
    """Trial k as (row so far, scenario, keyword arguments of ``Scenario.run``).

    Raises InputError when the drawn values are rejected by the scenario."""
    cols, overrides, attitude, Omega0, J_scale = draw(sweep, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the spec's load already showed the scenario's warnings
        scen = sweep.base.with_overrides(overrides) if overrides else sweep.base
    R_d0 = np.asarray(scen.reference.evaluate(0.0)[0], float)
    R0 = scen.R0
    if attitude is not None:
        angle, axis, relative_to = attitude
        R_delta = exp(angle * np.asarray(axis, float))
        R0 = R_d0 @ R_delta if relative_to == "reference" else R_delta
    J = scen.J
    if J_scale is not None:
        J = scaled_inertia(scen.J, J_scale)
    cols["initial_error_deg"] = math.degrees(rotation_angle(R_d0.T @ R0))
    kw = dict(R0=R0, J=J, settle_threshold_deg=sweep.settle_threshold_deg)
    if Omega0 is not None:
        kw["Omega0"] = Omega0
    return cols, scen, kw
