"""RotorPy's parts of a flight, made from a ``Flight``: the trajectory (and the base of a user's own),
the wind, the vehicle's initial state and payload torque, and the controller flown.

RotorPy is imported inside these functions: the flight file is read (``spec``) without it.
"""

from __future__ import annotations

import importlib
import math
import warnings
from typing import TYPE_CHECKING

import numpy as np

from so3control.exceptions import InputError
from so3control.geometry import so3

if TYPE_CHECKING:
    from so3control.apps.flight.spec import ControllerSpec, Flight

class Trajectory:
    """Base of a user's own flight trajectory, named in a flight file as ``"module:Class"`` or
    ``"path/to/file.py:Class"`` with its keyword arguments under ``[trajectory.params]``.

    ``update(t)`` returns RotorPy's flat outputs at time ``t`` [s]: a dict of ``x``, ``x_dot``,
    ``x_ddot``, ``x_dddot``, ``x_ddddot`` (world frame, (3,) arrays [m, m/s, ...]) and ``yaw``,
    ``yaw_dot``, ``yaw_ddot`` [rad, rad/s, rad/s²]. A file can name only a subclass of this class or
    a trajectory class of RotorPy's own ``rotorpy.trajectories`` package: nothing else is called.
    """

    SLOT = "trajectories"  # a plugin's entry-point group: so3control.trajectories

    def update(self, t: float) -> dict:
        raise NotImplementedError


ROTORPY_TRAJECTORIES = "rotorpy.trajectories."


def trajectory_class(kind: str) -> type:
    """The class a flight file's ``trajectory.type = "module:Class"`` names, checked before anything
    is called: a class defined in a module of ``rotorpy.trajectories`` (RotorPy's trajectories share no
    base class), or a subclass of :class:`Trajectory` (anywhere, as for every other component slot)."""
    from so3control.components._user import load_class

    module, _, cls = kind.rpartition(":")
    if not module.startswith(ROTORPY_TRAJECTORIES):
        return load_class(kind, Trajectory, "trajectory")
    if not all(p.isidentifier() for p in module.split(".")) or not cls.isidentifier():
        raise InputError(f"`trajectory.type` {kind!r} must be 'package.module:Class'")
    listed = _rotorpy_trajectory_modules()
    if module[len(ROTORPY_TRAJECTORIES):] not in listed:  # nothing is imported that RotorPy does not list
        raise InputError(f"`trajectory.type` {kind!r}: {module!r} is not a module of rotorpy.trajectories "
                         f"(it has {', '.join(sorted(listed))}); nothing was imported")
    try:
        obj = getattr(importlib.import_module(module), cls, None)
    except ImportError as e:
        raise InputError(f"`trajectory.type`: cannot load {kind!r} ({e}); e.g. "
                         "'rotorpy.trajectories.speed_traj:ConstantSpeed'") from None
    if obj is None:
        raise InputError(f"`trajectory.type`: module {module!r} has no {cls!r}; e.g. "
                         "'rotorpy.trajectories.speed_traj:ConstantSpeed'")
    if not (isinstance(obj, type) and obj.__module__.startswith(ROTORPY_TRAJECTORIES)
            and callable(getattr(obj, "update", None))):
        raise InputError(f"`trajectory.type`: {kind!r} is not a trajectory class of rotorpy.trajectories (a class "
                         "with update(t)); name one, or a subclass of so3control.apps.flight.Trajectory")
    return obj


def _rotorpy_trajectory_modules() -> set[str]:
    """The modules of RotorPy's ``rotorpy.trajectories`` package, by name (listed, none imported)."""
    import pkgutil

    try:
        package = importlib.import_module(ROTORPY_TRAJECTORIES.rstrip("."))
    except ImportError as e:
        raise InputError(f"`trajectory.type`: RotorPy's trajectories cannot be loaded ({e}); "
                         "pip install 'so3control[rotorpy]'") from None
    return {info.name for info in pkgutil.iter_modules(package.__path__)}


def make_trajectory(spec: dict):
    """A fresh RotorPy trajectory object (some hold state, e.g. ForwardYaw)."""
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.trajectories.lissajous_traj import TwoDLissajous

    kind = spec["type"]
    yaw = "forward" if spec.get("yaw") == "forward" else None
    if kind == "hover":
        return HoverTraj(x0=spec["position"], yaw_traj=yaw)
    if kind == "step":
        return HoverTraj(x0=spec["to"], yaw_traj=yaw)
    if kind == "circle":
        return ThreeDCircularTraj(center=spec["center"], radius=spec["radius"], freq=spec["freq_hz"], yaw_traj=yaw)
    if kind == "lissajous":
        return TwoDLissajous(A=spec["A"], B=spec["B"], a=spec["a"], b=spec["b"], delta=spec["delta"],
                             x_offset=spec["x_offset"], y_offset=spec["y_offset"], height=spec["height"], yaw_traj=yaw)
    params = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in spec["params"].items()}
    try:
        return spec["class"](**params)
    except TypeError as e:
        raise InputError(f"`trajectory.params` for {kind}: {e}") from None

def dryden_classes():
    try:
        from rotorpy.wind.dryden_winds import DrydenGust, DrydenGustLP
    except ImportError as e:
        raise InputError(f"RotorPy's Dryden wind needs {e.name!r} (rotorpy/wind/dryden_utils.py imports torch at "
                         "the top although the model is numpy); `pip install torch`, or use wind type sinusoid, "
                         "ladder or constant") from None
    return DrydenGust, DrydenGustLP

def make_wind(spec: dict, dt: float):
    """A fresh RotorPy wind profile (``update(t, position)`` → world-frame wind [m/s] (3,))."""
    from rotorpy.wind import default_winds as W

    kind = spec["type"]
    if kind == "none":
        return W.NoWind()
    if kind == "constant":
        return W.ConstantWind(*spec["velocity"])
    if kind == "sinusoid":
        return W.SinusoidWind(spec["amplitude"], spec["frequency_hz"], spec["phase"])
    if kind == "ladder":
        return W.LadderWind(spec["min"], spec["max"], spec["duration"], spec["steps"].astype(int), spec["random"])
    DrydenGust, DrydenGustLP = dryden_classes()
    if kind == "dryden":
        return DrydenGust(dt, spec["mean"], spec["std"], spec["altitude"])
    return DrydenGustLP(dt, spec["mean"], spec["std"], spec["altitude"], spec["tau"])



def initial_state(flight: Flight, trajectory) -> dict:
    """On the reference at t = 0 (``step``: at rest at ``from``), rotors holding the thrust."""
    qp = flight.quad_params
    from so3control.apps.rotorpy import _E3 as E3
    from so3control.apps.rotorpy import G, attitude_from_force

    flat = trajectory.update(0.0)
    if flight.trajectory["type"] == "step":
        x, v, acc = flight.trajectory["from"], np.zeros(3), np.zeros(3)
    else:
        x, v, acc = (np.asarray(flat[k], dtype=float) for k in ("x", "x_dot", "x_ddot"))
    F = qp["mass"] * (acc + G * E3)
    R, _, _ = attitude_from_force(F, np.zeros(3), np.zeros(3), float(flat["yaw"]), 0.0, 0.0)
    w_rotor = math.sqrt(np.linalg.norm(F) / (qp["num_rotors"] * qp["k_eta"]))
    return {"x": np.array(x, dtype=float), "v": np.array(v, dtype=float),
            "q": so3.quat_xyzw_from_R(R),  # RotorPy's order [x, y, z, w]
            "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(int(qp["num_rotors"]), w_rotor)}


def payload(flight: Flight):
    if not flight.disturbances:
        return None
    terms = flight.disturbances

    def d(t):
        return sum((a * term(t) for term, a in terms), np.zeros(3))

    return d


def make_controller(flight: Flight, spec: ControllerSpec | None):
    """RotorPy's SE3Control (spec None) or the adapter with the listed law."""
    from rotorpy.controllers.quadrotor_control import SE3Control

    from so3control.apps.rotorpy import SO3AttitudeControl

    if spec is None:
        return SE3Control(flight.quad_params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the printed preset's k_c ≤ 1 is the point of that preset
        return SO3AttitudeControl(flight.quad_params, spec.type, spec.preset, gains=spec.gains, rates=spec.rates,
                                  filter_tau=spec.filter_tau, lead=spec.lead, aero=flight.aero)
