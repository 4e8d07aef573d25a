"""Flights on RotorPy's quadrotor: a flight file, the flight, its log, metrics, figures, comparison.

A flight file (TOML, SI units)::

    name = "circle"
    description = "..."
    [vehicle]
    name = "crazyflie"            # or "hummingbird" (RotorPy's cited parameter files)
    # params = "my_quad.py"       # or a parameter file: a .py defining `quad_params` (RotorPy's
    #                               form, read as data, never run) or a .toml with the same keys
    aero = false                  # RotorPy's aerodynamics (parasitic and rotor drag, inflow, lift)
    [trajectory]
    type = "circle"               # hover, step, circle, lissajous, or "module:Class": a RotorPy
    radius = 1.0                  #   trajectory class (rotorpy.trajectories.*) or a subclass of
                                  #   so3control.flight.Trajectory, its arguments in [trajectory.params]
    freq_hz = 0.2
    [wind]                        # world-frame wind [m/s]; acts only through the aerodynamics
    type = "none"                 # none, constant, sinusoid, ladder, dryden, dryden_lp
    [[disturbance]]               # body torques on the vehicle (a payload), as in scenario files
    type = "constant"             #   constant, sinusoid, ramp, impulse, gust
    value = [0.5, 0.0, 0.0]       #   [N·m]
    onset = 3.0
    scale = "inertia"             #   optional: values are for the paper's body J_REF, times
                                  #   α = tr J / tr J_REF of the vehicle (the same angular acceleration)
    [[controller]]                # one table per attitude law flown (the first is the default)
    type = "continuous_smc"
    preset = "levant"
    gains = { k_o = 8.0 }         # optional
    label = "levant"              # optional (default type/preset)
    rates = "flatness"            # optional: flatness, difference, zero (see so3control.rotorpy)
    filter_tau = 0.005            # optional [s]: the low-pass of rates = "difference"
    lead = true                   # optional: command τ + τ_m dτ/dt where the law gives dτ/dt
    [simulation]
    control_rate_hz = 500         # RotorPy's sim_rate: the controller runs once per step
    duration = 10.0               # [s]
    startup = 2.0                 # [s] metrics are taken after this
    seed = 0                      # numpy's global RNG (RotorPy's wind and sensors draw from it)

Trajectory types and their keys (defaults in ``TRAJECTORY_KEYS``): ``hover`` (position);
``step`` (from, to: the vehicle starts at rest at ``from`` and the reference is ``to``);
``circle`` (center, radius, freq_hz: RotorPy's ThreeDCircularTraj, numbers or per axis);
``lissajous`` (A, B, a, b [rad/s], delta, x_offset, y_offset, height: TwoDLissajous). Every
flight except ``step`` starts on its reference at t = 0: position, velocity, the attitude that
gives the reference acceleration, rotors at the speed that holds that thrust.

``fly(flight, controller)`` returns a ``FlightResult``: the log (``columns``/``data``), ``metrics``
(see ``METRICS``) and a status. ``write(result, out)`` writes ``timeseries.parquet``,
``metrics.json`` and figures; ``compare(flight, out)`` flies SE3 and every listed controller and
writes ``results.csv``, ``report.md`` and overlay figures.
"""

from __future__ import annotations

import csv
import importlib
import importlib.util
import io
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from so3control import _files, _paramfile, so3
from so3control.controllers import CONTROLLERS
from so3control.controllers.base import J_REF
from so3control.exceptions import (
    InputError,
    check_keys,
    finite_array,
    positive,
    spd_matrix,
    string,
    suggest,
    table,
    tables,
    whole,
)

PACKAGE = "so3control.flights"
LOST_DEG = 90.0  # [deg] an attitude error above this is a lost vehicle, whatever RotorPy's exit status
SE3_LABEL = "se3"
FLIGHT_KEYS = {"name", "description", "vehicle", "trajectory", "wind", "disturbance", "controller", "simulation"}
VEHICLE_KEYS = {"name", "params", "aero"}
VEHICLES = {"crazyflie": "rotorpy.vehicles.crazyflie_params", "hummingbird": "rotorpy.vehicles.hummingbird_params"}
TRAJECTORY_KEYS = {
    "hover": {"position": [0.0, 0.0, 0.0]},
    "step": {"from": [0.0, 0.0, 0.0], "to": [0.5, 0.0, 0.0]},
    "circle": {"center": [0.0, 0.0, 0.0], "radius": [1.0, 1.0, 0.0], "freq_hz": 0.2},
    "lissajous": {"A": 1.0, "B": 1.0, "a": 1.0, "b": 2.0, "delta": 0.0, "x_offset": 0.0, "y_offset": 0.0,
                  "height": 0.0},
}
WIND_KEYS = {
    "none": {},
    "constant": {"velocity": [0.0, 0.0, 0.0]},
    "sinusoid": {"amplitude": [1.0, 1.0, 1.0], "frequency_hz": [1.0, 1.0, 1.0], "phase": [0.0, 0.0, 0.0]},
    "ladder": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0], "duration": [1.0, 1.0, 1.0],
               "steps": [5, 5, 5], "random": False},
    "dryden": {"mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0], "altitude": 2.0},
    "dryden_lp": {"mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0], "altitude": 2.0, "tau": 0.1},
}
CONTROLLER_KEYS = {"label", "type", "preset", "gains", "rates", "filter_tau", "lead"}
SIMULATION_DEFAULTS = {"control_rate_hz": 500.0, "duration": 10.0, "startup": 2.0, "seed": 0}
QUAD_PARAM_KEYS = ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "num_rotors", "rotor_pos", "rotor_directions",
                   "rotor_speed_min", "rotor_speed_max", "k_eta", "k_m", "tau_m",
                   "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap")  # the last six: SE3Control reads them
# RotorPy's optional parameters (read with .get) that are numbers ≥ 0 when present
QUAD_PARAM_OPTIONAL = ("k_h", "motor_noise_std", "k_w", "k_v", "kp_att", "kd_att", "ground_friction_beta")
MAX_ROTORS = 64
MAX_MAGNITUDE = 1e100  # no vehicle parameter in SI units comes near; 1e308 overflows the checks themselves
MAX_LADDER_STEPS = 10_000
SEED_MAX = 2**32 - 1  # numpy's global seed (np.random.seed) takes 0 ... 2**32 - 1

# (column, unit, meaning); every one is better when smaller
METRICS = (
    ("position_rms_mm", "mm", "RMS of |x − x_ref| after the start-up"),
    ("position_peak_mm", "mm", "largest |x − x_ref| after the start-up"),
    ("attitude_rms_deg", "°", "RMS of the angle between R and the position loop's R_d after the start-up"),
    ("attitude_peak_deg", "°", "largest such angle after the start-up"),
    ("saturation_time_s", "s", "time any rotor is commanded outside [rotor_speed_min, rotor_speed_max]"),
    ("dhat_error_rms", "N·m", "RMS of d̄ − d after the start-up (d: payload + aerodynamic moments, from the model)"),
    ("wall_time_s", "s", "wall-clock time of the flight (RotorPy is pure Python)"),
)


@dataclass
class ControllerSpec:
    label: str
    type: str
    preset: str | None = None
    gains: dict = field(default_factory=dict)
    rates: str = "flatness"
    filter_tau: float = 0.005  # [s] the low-pass of rates = "difference"
    lead: bool = True


@dataclass
class Flight:
    """A validated flight file. ``quad_params`` is the RotorPy vehicle dict."""

    name: str
    description: str
    vehicle: str
    quad_params: dict
    aero: bool
    trajectory: dict
    wind: dict
    disturbances: list
    controllers: list[ControllerSpec]
    control_rate_hz: float
    duration: float
    startup: float
    seed: int
    raw: dict
    source: str

    @property
    def J(self) -> np.ndarray:
        q = self.quad_params
        return np.array([[q["Ixx"], q["Ixy"], q["Ixz"]], [q["Ixy"], q["Iyy"], q["Iyz"]],
                         [q["Ixz"], q["Iyz"], q["Izz"]]])

    def controller(self, label: str | None = None) -> ControllerSpec | None:
        """The listed controller of this label (default the first); None for SE3."""
        if label is None:
            return self.controllers[0]
        if label == SE3_LABEL:
            return None
        for c in self.controllers:
            if c.label == label:
                return c
        labels = [SE3_LABEL] + [c.label for c in self.controllers]
        raise InputError(f"no controller {label!r} in flight {self.name!r}" + suggest(label, labels))

    def with_changes(self, vehicle: str | None = None, duration: float | None = None) -> Flight:
        raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.raw.items()}
        if vehicle is not None:
            raw["vehicle"] = {k: v for k, v in raw.get("vehicle", {}).items() if k == "aero"}
            raw["vehicle"]["params" if vehicle.endswith((".py", ".toml")) else "name"] = vehicle
        if duration is not None:  # a shorter flight keeps at least half of it after the start-up
            sim = raw.setdefault("simulation", {})
            sim["duration"] = positive("--duration", duration)
            sim["startup"] = min(self.startup, 0.5 * sim["duration"])
        return from_dict(raw, self.source)


# -- reading -------------------------------------------------------------------------------------


def _vec3(where: str, v) -> np.ndarray:
    a = finite_array(where, v)
    if a.shape == ():
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise InputError(f"`{where}` must be a number or 3 numbers (x, y, z), got {v!r}")
    return a


def _quad_params(sec: dict) -> tuple[str, dict]:
    if "params" in sec and "name" in sec:
        raise InputError("`vehicle`: give `name` (crazyflie, hummingbird) or `params` (a file), not both")
    if "params" in sec:
        path = Path(string("vehicle.params", sec["params"])).expanduser()
        if path.suffix not in (".py", ".toml"):
            raise InputError(f"`vehicle.params` must be a .py or .toml file, got {str(path)!r}")
        if not _files.exists(path):
            raise InputError(f"`vehicle.params`: no file {str(path)!r}; give a .py defining `quad_params` or a .toml")
        if path.suffix == ".py":
            qp = _paramfile.read_quad_params(path)
        else:
            try:
                text = _files.read_file(path, "`vehicle.params`", hint="; give a .py or a .toml parameter file")
            except InputError as e:
                raise InputError(f"`vehicle.params`: {e}") from None
            qp = _files.parse_toml(text, f"`vehicle.params` file {str(path)!r}")
        name = path.stem
    else:
        name = string("vehicle.name", sec.get("name", "crazyflie"))
        if name not in VEHICLES:
            raise InputError(f"`vehicle.name` is {name!r}" + suggest(name, VEHICLES)
                             + "; or give `vehicle.params` = a parameter file")
        qp = importlib.import_module(VEHICLES[name]).quad_params
    return name, check_quad_params(qp)


def check_quad_params(qp) -> dict:
    """RotorPy's vehicle parameters ``qp`` checked (every key RotorPy reads: its type, shape and
    range), as a new dict with numbers as floats and vectors as arrays."""
    if not isinstance(qp, dict):
        raise InputError(f"`vehicle`: the parameters must be a table (RotorPy's quad_params), got {type(qp).__name__}")
    qp = dict(qp)
    missing = [k for k in QUAD_PARAM_KEYS if k not in qp]
    if missing:
        raise InputError(f"`vehicle`: the parameters lack {', '.join(missing)} (RotorPy's quad_params keys)")
    n = qp["num_rotors"]
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    qp["num_rotors"] = n = whole("vehicle.num_rotors", n, 1, MAX_ROTORS)
    if not isinstance(qp["rotor_pos"], dict) or len(qp["rotor_pos"]) != n:
        raise InputError("`vehicle.rotor_pos` must be a table of num_rotors positions [m], e.g. r1 = [x, y, z]")
    qp["rotor_pos"] = {k: _vec3(f"vehicle.rotor_pos.{k}", v) for k, v in qp["rotor_pos"].items()}
    dirs = finite_array("vehicle.rotor_directions", qp["rotor_directions"], (n,))
    if not np.all(np.abs(dirs) == 1.0):
        raise InputError(f"`vehicle.rotor_directions` must be num_rotors entries of 1 or -1, "
                         f"got {qp['rotor_directions']!r}")
    qp["rotor_directions"] = dirs
    for k in ("mass", "Ixx", "Iyy", "Izz", "k_eta", "k_m", "tau_m", "rotor_speed_max"):
        qp[k] = positive(f"vehicle.{k}", qp[k])
    for k in ("Ixy", "Ixz", "Iyz"):
        qp[k] = float(finite_array(f"vehicle.{k}", qp[k], ()))
    for k in ("rotor_speed_min", "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap") + QUAD_PARAM_OPTIONAL:
        if k in qp:
            qp[k] = float(finite_array(f"vehicle.{k}", qp[k], ()))
            if qp[k] < 0.0:
                raise InputError(f"`vehicle.{k}` must be ≥ 0, got {qp[k]:g}")
    if not qp["rotor_speed_min"] < qp["rotor_speed_max"]:
        raise InputError(f"`vehicle.rotor_speed_min` = {qp['rotor_speed_min']:g} must be below `rotor_speed_max` = "
                         f"{qp['rotor_speed_max']:g} [rad/s]")
    if "rI" in qp:
        qp["rI"] = _vec3("vehicle.rI", qp["rI"])
    for k, v in qp.items():
        if k in QUAD_PARAM_KEYS + QUAD_PARAM_OPTIONAL + ("rI",) and np.max(np.abs(
                np.concatenate([np.ravel(x) for x in v.values()]) if isinstance(v, dict) else v)) > MAX_MAGNITUDE:
            raise InputError(f"`vehicle.{k}` = {v!r} is beyond {MAX_MAGNITUDE:g} in size, outside any vehicle in SI "
                             "units; check the value and its unit")
    J = np.array([[qp["Ixx"], qp["Ixy"], qp["Ixz"]], [qp["Ixy"], qp["Iyy"], qp["Iyz"]],
                  [qp["Ixz"], qp["Iyz"], qp["Izz"]]])
    spd_matrix("vehicle inertia [[Ixx, Ixy, Ixz], ...]", J)
    return qp


class Trajectory:
    """Base of a user's own flight trajectory, named in a flight file as ``"module:Class"`` or
    ``"path/to/file.py:Class"`` with its keyword arguments under ``[trajectory.params]``.

    ``update(t)`` returns RotorPy's flat outputs at time ``t`` [s]: a dict of ``x``, ``x_dot``,
    ``x_ddot``, ``x_dddot``, ``x_ddddot`` (world frame, (3,) arrays [m, m/s, ...]) and ``yaw``,
    ``yaw_dot``, ``yaw_ddot`` [rad, rad/s, rad/s²]. A file can name only a subclass of this class or
    a trajectory class of RotorPy's own ``rotorpy.trajectories`` package: nothing else is called.
    """

    def update(self, t: float) -> dict:
        raise NotImplementedError


ROTORPY_TRAJECTORIES = "rotorpy.trajectories."


def trajectory_class(kind: str) -> type:
    """The class a flight file's ``trajectory.type = "module:Class"`` names, checked before anything
    is called: a class defined in a module of ``rotorpy.trajectories`` (RotorPy's trajectories share no
    base class), or a subclass of :class:`Trajectory` (anywhere, as for every other component slot)."""
    from so3control._user import load_class

    module, _, cls = kind.rpartition(":")
    if not module.startswith(ROTORPY_TRAJECTORIES):
        return load_class(kind, Trajectory, "trajectory")
    if not all(p.isidentifier() for p in module.split(".")) or not cls.isidentifier():
        raise InputError(f"`trajectory.type` {kind!r} must be 'package.module:Class'")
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
                         "with update(t)); name one, or a subclass of so3control.flight.Trajectory")
    return obj


def _trajectory(sec: dict) -> dict:
    kind = sec.get("type", "hover")
    if not isinstance(kind, str):
        raise InputError(f"`trajectory.type` must be a name or 'module:Class', got {kind!r}")
    if ":" in kind:
        check_keys("trajectory.", sec, {"type", "params", "start"})
        obj = trajectory_class(kind)
        cls = obj.__name__
        params = sec.get("params", {})
        if not isinstance(params, dict):
            raise InputError(f"`trajectory.params` must be a table of {cls}'s keyword arguments, got {params!r}")
        return {"type": kind, "class": obj, "params": dict(params)}
    if kind not in TRAJECTORY_KEYS:
        raise InputError(f"`trajectory.type` is {kind!r}" + suggest(kind, TRAJECTORY_KEYS)
                         + " (or 'module:Class' for any RotorPy trajectory)")
    check_keys("trajectory.", sec, {"type", "yaw"} | set(TRAJECTORY_KEYS[kind]))
    out = {"type": kind, "yaw": sec.get("yaw", "zero")}
    if out["yaw"] not in ("zero", "forward"):
        raise InputError(f"`trajectory.yaw` is {out['yaw']!r}; choose 'zero' or 'forward' (RotorPy's ForwardYaw)")
    for k, default in TRAJECTORY_KEYS[kind].items():
        v = sec.get(k, default)
        if isinstance(default, list) or k in ("radius", "freq_hz"):
            out[k] = _vec3(f"trajectory.{k}", v)
        else:
            out[k] = float(finite_array(f"trajectory.{k}", v, ()))
    return out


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


def _wind(sec: dict, aero: bool) -> dict:
    kind = string("wind.type", sec.get("type", "none"))
    if kind not in WIND_KEYS:
        raise InputError(f"`wind.type` is {kind!r}" + suggest(kind, WIND_KEYS))
    check_keys("wind.", sec, {"type"} | set(WIND_KEYS[kind]))
    out = {"type": kind}
    for k, default in WIND_KEYS[kind].items():
        v = sec.get(k, default)
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise InputError(f"`wind.{k}` must be true or false, got {v!r}")
            out[k] = v
        elif isinstance(default, list):
            out[k] = _vec3(f"wind.{k}", v)
        else:
            out[k] = positive(f"wind.{k}", v)
    if kind == "ladder":
        steps = out["steps"]
        if not (np.all(steps == np.round(steps)) and np.all(steps >= 1) and np.all(steps <= MAX_LADDER_STEPS)):
            raise InputError(f"`wind.steps` must be whole numbers in [1, {MAX_LADDER_STEPS}] (per axis), "
                             f"got {sec['steps']!r}")
        if not np.all(out["duration"] > 0):
            raise InputError(f"`wind.duration` must be positive [s] (per axis), got {sec.get('duration')!r}")
        if not np.all(out["min"] <= out["max"]):
            raise InputError("`wind.min` must be ≤ `wind.max` on every axis")
    for k in ("std",):
        if k in out and not np.all(out[k] >= 0):
            raise InputError(f"`wind.{k}` must be ≥ 0 on every axis, got {sec.get(k)!r}")
    if kind.startswith("dryden"):
        _dryden()  # fail at load time, not mid-flight
    if kind != "none" and not aero:
        raise InputError("`wind` acts on RotorPy's vehicle only through the aerodynamics; set `vehicle.aero = true` "
                         "or `wind.type = \"none\"`")
    return out


def _dryden():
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
    DrydenGust, DrydenGustLP = _dryden()
    if kind == "dryden":
        return DrydenGust(dt, spec["mean"], spec["std"], spec["altitude"])
    return DrydenGustLP(dt, spec["mean"], spec["std"], spec["altitude"], spec["tau"])


def _disturbances(items, J) -> list:
    from so3control import scenario as sc

    items = tables("disturbance", items, '[[disturbance]] type = "constant", value = [0.5, 0, 0]')
    alpha = float(np.trace(J) / np.trace(J_REF))
    out = []
    for i, sec in enumerate(items):
        sec = dict(sec)
        string(f"disturbance[{i}].type", sec.get("type"))  # as the scenario files' type check does
        if "seed" in sec:
            whole(f"disturbance[{i}].seed", sec["seed"], 0)
        scale = sec.pop("scale", None)
        if scale not in (None, "inertia"):
            raise InputError(f"`disturbance[{i}].scale` is {scale!r}; the only choice is \"inertia\" "
                             "(values for the paper's body, times tr J / tr J_REF)")
        try:
            (term,) = sc.parse_disturbances([sec])  # the scenario files' disturbance terms, one parser
        except InputError as e:
            raise InputError(str(e).replace("disturbance[0]", f"disturbance[{i}]")) from None
        out.append((term, alpha if scale else 1.0))
    return out


def _controllers(items) -> list[ControllerSpec]:
    items = tables("controller", items, '[[controller]] type = "continuous_smc", preset = "levant"')
    if not items:
        raise InputError("a flight needs at least one [[controller]] (type = \"continuous_smc\", preset = \"levant\")")
    from so3control.rotorpy import RATES

    specs = []
    for i, c in enumerate(items):
        check_keys(f"controller[{i}].", c, CONTROLLER_KEYS)
        if "type" not in c:
            raise InputError(f"`controller[{i}]` needs `type`" + suggest("", CONTROLLERS))
        kind = string(f"controller[{i}].type", c["type"])
        if kind not in CONTROLLERS:
            raise InputError(f"`controller[{i}].type` is {kind!r}" + suggest(kind, CONTROLLERS))
        rates = string(f"controller[{i}].rates", c.get("rates", "flatness"))
        if rates not in RATES:
            raise InputError(f"`controller[{i}].rates` is {rates!r}" + suggest(rates, RATES))
        preset = string(f"controller[{i}].preset", c.get("preset"), optional=True)
        gains = table(f"controller[{i}].gains", c.get("gains", {}), "gains = { k_o = 8.0 }")
        label = string(f"controller[{i}].label", c.get("label"), optional=True) or "/".join(
            x for x in (kind, preset) if x)
        tau = float(finite_array(f"controller[{i}].filter_tau", c.get("filter_tau", 0.005), ()))
        if tau < 0:
            raise InputError(f"`controller[{i}].filter_tau` must be ≥ 0 [s], got {tau:g}")
        lead = c.get("lead", True)
        if not isinstance(lead, bool):
            raise InputError(f"`controller[{i}].lead` must be true or false, got {lead!r}")
        spec = ControllerSpec(label, kind, preset, dict(gains), rates, tau, lead)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            CONTROLLERS[kind](J_REF, spec.preset, **spec.gains)  # validate preset and gains now
        specs.append(spec)
    labels = [s.label for s in specs] + [SE3_LABEL]
    if len(set(labels)) != len(labels):
        raise InputError(f"controller labels must be unique and not {SE3_LABEL!r}, got {labels[:-1]}; set `label`")
    return specs


def from_dict(raw: dict, source: str = "<dict>") -> Flight:
    """Validate a parsed flight file and build its parts."""
    if importlib.util.find_spec("rotorpy") is None:
        raise InputError("flights need RotorPy: pip install 'so3control[rotorpy]' (or pip install rotorpy)")
    check_keys("", raw, FLIGHT_KEYS)
    veh = table("vehicle", raw.get("vehicle", {}), 'vehicle = { name = "crazyflie" }')
    check_keys("vehicle.", veh, VEHICLE_KEYS)
    aero = veh.get("aero", False)
    if not isinstance(aero, bool):
        raise InputError(f"`vehicle.aero` must be true or false, got {aero!r}")
    vname, qp = _quad_params(veh)
    sim = table("simulation", raw.get("simulation", {}))
    check_keys("simulation.", sim, set(SIMULATION_DEFAULTS))
    s = {**SIMULATION_DEFAULTS, **sim}
    rate = positive("simulation.control_rate_hz", s["control_rate_hz"])
    duration = positive("simulation.duration", s["duration"])
    startup = float(finite_array("simulation.startup", s["startup"], ()))
    if not 0.0 <= startup < duration:
        raise InputError(f"`simulation.startup` must lie in [0, duration = {duration:g}) s, got {startup:g}")
    seed = whole("simulation.seed", s["seed"], 0, SEED_MAX)  # numpy's global seed; more fails mid-flight
    name = string("name", raw.get("name", Path(source).stem))
    description = string("description", raw.get("description", ""))
    traj = table("trajectory", raw.get("trajectory", {}), 'trajectory = { type = "circle", radius = 1.0 }')
    wind = table("wind", raw.get("wind", {}), 'wind = { type = "none" }')
    flight = Flight(
        name=name, description=description, vehicle=vname,
        quad_params=qp, aero=aero, trajectory=_trajectory(traj),
        wind=_wind(wind, aero), disturbances=[], controllers=_controllers(raw.get("controller", [])),
        control_rate_hz=rate, duration=duration, startup=startup, seed=seed, raw=raw, source=source)
    flight.disturbances = _disturbances(raw.get("disturbance", []), flight.J)
    return flight


def builtin_names() -> list[str]:
    return _files.builtin_names(PACKAGE)


def builtin_text(name: str) -> str:
    return _files.builtin_text(PACKAGE, name, "flight")


def loads(text: str, source: str = "<string>") -> Flight:
    raw = _files.parse_toml(text, source)
    return from_dict(raw, source)


def load(path_or_name) -> Flight:
    """A flight from a TOML file, or a built-in flight by name (``builtin_names()``)."""
    text, source, _ = _files.read(path_or_name, PACKAGE, "flight")
    return loads(text, source)


# -- flying --------------------------------------------------------------------------------------


@dataclass
class FlightResult:
    """The log of one flight: ``data`` (n, len(columns)), columns named ``<signal>_<axis>``;
    ``metrics`` (``METRICS``), ``status`` ("ok" or RotorPy's failure), ``controller`` its label."""

    flight: str
    vehicle: str
    controller: str
    columns: tuple[str, ...]
    data: np.ndarray
    metrics: dict
    status: str
    has_dhat: bool

    @property
    def success(self) -> bool:
        return self.status == "ok"

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def vec(self, prefix: str, axes: str = "xyz") -> np.ndarray:
        return np.column_stack([self.column(f"{prefix}_{a}") for a in axes])

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    def _repr_html_(self) -> str:
        from so3control.html import flight_html  # in a notebook: the figures of the fly report page

        return flight_html(self)

    def to_parquet(self, path) -> Path:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({c: self.data[:, i] for i, c in enumerate(self.columns)})
        path = Path(path)
        pq.write_table(table, path)
        return path


def _initial_state(flight: Flight, trajectory) -> dict:
    """On the reference at t = 0 (``step``: at rest at ``from``), rotors holding the thrust."""
    qp = flight.quad_params
    from so3control.rotorpy import _E3 as E3
    from so3control.rotorpy import G, attitude_from_force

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


def _payload(flight: Flight):
    if not flight.disturbances:
        return None
    terms = flight.disturbances

    def d(t):
        return sum((a * term(t) for term, a in terms), np.zeros(3))

    return d


def make_controller(flight: Flight, spec: ControllerSpec | None):
    """RotorPy's SE3Control (spec None) or the adapter with the listed law."""
    from rotorpy.controllers.quadrotor_control import SE3Control

    from so3control.rotorpy import SO3AttitudeControl

    if spec is None:
        return SE3Control(flight.quad_params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the printed preset's k_c ≤ 1 is the point of that preset
        return SO3AttitudeControl(flight.quad_params, spec.type, spec.preset, gains=spec.gains, rates=spec.rates,
                                  filter_tau=spec.filter_tau, lead=spec.lead, aero=flight.aero)


def fly(flight: Flight, controller: str | None = None) -> FlightResult:
    """Fly the flight with the listed controller of label ``controller`` (default the first;
    ``"se3"``: RotorPy's SE3Control), every one under RotorPy's ``cmd_ctbm`` abstraction."""
    from rotorpy.environments import Environment

    from so3control.rotorpy import PayloadMultirotor, applied_torque

    spec = flight.controller(controller)
    label = SE3_LABEL if spec is None else spec.label
    qp = flight.quad_params
    rng_state = np.random.get_state()
    np.random.seed(flight.seed)
    try:
        trajectory = make_trajectory(flight.trajectory)
        payload = _payload(flight)
        vehicle = PayloadMultirotor(qp, initial_state=_initial_state(flight, trajectory),
                                    control_abstraction="cmd_ctbm", aero=flight.aero, disturbance=payload)
        ctrl = make_controller(flight, spec)
        env = Environment(vehicle, ctrl, trajectory, wind_profile=make_wind(flight.wind, 1.0 / flight.control_rate_hz),
                          sim_rate=flight.control_rate_hz)
        t0 = time.perf_counter()
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            r = env.run(t_final=flight.duration, terminate=False)
        wall = time.perf_counter() - t0
    finally:
        np.random.set_state(rng_state)
    import matplotlib.pyplot as plt

    plt.close("all")  # RotorPy's Environment.run builds a Plotter; nothing is shown
    st, cmd, flat = r["state"], r["control"], r["flat"]
    t = np.asarray(r["time"], dtype=float)
    n = len(t)
    R = np.array([so3.R_from_quat_xyzw(q) for q in st["q"]])  # RotorPy's q is [x, y, z, w]
    R_d = (np.array(cmd["cmd_R_d"]) if "cmd_R_d" in cmd else
           np.array([so3.R_from_quat_xyzw(q) for q in cmd["cmd_q"]]))  # SE3's R_d, [x, y, z, w]
    att = np.degrees([so3.rotation_angle(Rd.T @ Ri) for Rd, Ri in zip(R_d, R)])
    e_x = st["x"] - flat["x"]
    f_to_TM = ctrl.f_to_TM
    tau_app = np.array([applied_torque(w, f_to_TM, qp["k_eta"]) for w in st["rotor_speeds"]])
    d_true = np.zeros((n, 3))
    base = super(PayloadMultirotor, vehicle)  # Multirotor's own wrench: rotors (+ aerodynamics)
    for i in range(n):
        if flight.aero:
            airspeed = R[i].T @ (st["v"][i] - st["wind"][i])
            d_true[i] = base.compute_body_wrench(st["w"][i], st["rotor_speeds"][i], airspeed)[1] - tau_app[i]
        d_true[i] += vehicle.payload_torque(t[i])
    dhat = np.array(cmd["dhat"]) if "dhat" in cmd else np.full((n, 3), np.nan)
    speeds_cmd = np.asarray(cmd["cmd_motor_speeds"], dtype=float)
    sat = (speeds_cmd < qp["rotor_speed_min"]) | (speeds_cmd > qp["rotor_speed_max"]) | ~np.isfinite(speeds_cmd)
    quat_d = np.array([so3.quat_xyzw_from_R(Rd) for Rd in R_d])
    columns, blocks = ["t"], [t[:, None]]

    def add(prefix, x, axes="xyz"):
        columns.extend(f"{prefix}_{a}" for a in axes)
        blocks.append(np.asarray(x, dtype=float).reshape(n, len(axes)))

    add("x_ref", flat["x"])
    add("x", st["x"])
    add("e_x", e_x)
    add("v", st["v"])
    add("quat_xyzw", st["q"], "xyzw")
    add("quat_d_xyzw", quat_d, "xyzw")
    add("Omega", st["w"])
    add("Omega_d", cmd["Omega_d"] if "Omega_d" in cmd else np.full((n, 3), np.nan))
    add("attitude_error", att[:, None], ("deg",))
    add("position_error", np.linalg.norm(e_x, axis=1)[:, None], ("m",))
    add("tau_cmd", cmd["cmd_moment"])
    add("tau_applied", tau_app)
    add("dhat", dhat)
    add("d", d_true)
    add("wind", st["wind"])
    rotors = "".join(str(i + 1) for i in range(int(qp["num_rotors"])))
    add("rotor_speed", st["rotor_speeds"], rotors)
    add("rotor_speed_cmd", speeds_cmd, rotors)
    data = np.hstack(blocks)
    exit_ok = r["exit"].name in ("TIMEOUT", "COMPLETE")
    finite = all(bool(np.isfinite(np.asarray(st[k], dtype=float)).all()) for k in ("x", "v", "q", "w", "rotor_speeds"))
    lost = np.flatnonzero(att > LOST_DEG)
    if lost.size:
        status = f"diverged: attitude error above {LOST_DEG:g}° at t = {t[lost[0]]:.3g} s"
    elif exit_ok and finite and t[-1] >= flight.duration - 1.5 / flight.control_rate_hz:
        status = "ok"
    elif not exit_ok:
        status = f"diverged at t = {t[-1]:.3g} s: {r['exit'].value}"
    else:
        status = f"diverged (non-finite) by t = {t[-1]:.3g} s"
    res = FlightResult(flight.name, flight.vehicle, label, tuple(columns), data, {}, status,
                       has_dhat=bool(np.isfinite(dhat).any()))
    res.metrics = measure(res, flight, sat, wall)
    return res


def measure(res: FlightResult, flight: Flight, saturated, wall: float) -> dict:
    """``METRICS`` of a flight, after ``flight.startup``."""
    from so3control import metrics as M

    t = res.t
    win = (flight.startup, None)
    dt = 1.0 / flight.control_rate_hz
    e = res.column("position_error_m")
    a = res.column("attitude_error_deg")
    d, dhat = res.vec("d"), res.vec("dhat")
    m = {
        "status": res.status,
        "position_rms_mm": 1e3 * M.rms(t, e, win),
        "position_peak_mm": 1e3 * M.max_abs(t, e, win),
        "attitude_rms_deg": M.rms(t, a, win),
        "attitude_peak_deg": M.max_abs(t, a, win),
        "saturation_time_s": float(np.count_nonzero(np.asarray(saturated).any(axis=1)) * dt),
        "dhat_error_rms": M.rms(t, dhat - d, win) if res.has_dhat else math.nan,
        "disturbance_rms": M.rms(t, d, win),
        "wall_time_s": wall,
    }
    return {k: (float(v) if not isinstance(v, str) else v) for k, v in m.items()}


# -- output --------------------------------------------------------------------------------------


def _figure(w=7.0, h=3.6):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h))


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def figures(results: dict, out, title: str = "") -> list[Path]:
    """Figures of one or more flights (label → FlightResult), overlaid: the 3-D path against the
    reference, position and attitude error, rotor speeds and d̄ against d (for one flight)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    first = next(iter(results.values()))
    fig = _figure(6, 5)
    ax = fig.add_subplot(projection="3d")
    ref = first.vec("x_ref")
    for label, r in results.items():
        ax.plot(*r.vec("x").T, lw=1.0, label=label)
    ax.plot(*ref.T, "k--", lw=1.4, label="reference", zorder=10)  # drawn last: on top of the paths
    # equal ranges on the three axes (at least 10 cm): a sub-millimetre wiggle stays sub-millimetre
    pts = np.vstack([ref] + [r.vec("x") for r in results.values()])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    center, half = 0.5 * (pts.min(axis=0) + pts.max(axis=0)), max(0.5 * float(np.ptp(pts, axis=0).max()), 0.05)
    for k, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(center[k] - 1.05 * half, center[k] + 1.05 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"path {title}", fontsize=10)
    paths.append(_save(fig, out / "path3d.png"))
    fig = _figure(7, 5.4)
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for label, r in results.items():
        ax1.semilogy(r.t, np.maximum(1e3 * r.column("position_error_m"), 1e-6), lw=1.0, label=label)
        ax2.semilogy(r.t, np.maximum(r.column("attitude_error_deg"), 1e-8), lw=1.0, label=label)
    ax1.set_ylabel("|x − x_ref| [mm]")
    ax2.set_ylabel("attitude error [deg]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax1.set_title(f"position and attitude error {title}", fontsize=10)
    paths.append(_save(fig, out / "errors.png"))
    fig = _figure()
    ax = fig.add_subplot()
    for j, (label, r) in enumerate(results.items()):
        speeds = r.data[:, [i for i, c in enumerate(r.columns) if c.startswith("rotor_speed_") and "cmd" not in c]]
        for k in range(speeds.shape[1]):
            ax.plot(r.t, speeds[:, k], lw=0.8, color=f"C{j}", label=label if k == 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"rotor speeds {title}", fontsize=10)
    paths.append(_save(fig, out / "rotor_speeds.png"))
    with_dhat = {k: r for k, r in results.items() if r.has_dhat}
    if with_dhat:
        fig = _figure(7, 5.4)
        axes = [fig.add_subplot(3, 1, i + 1) for i in range(3)]
        for i, ax in enumerate(axes):
            ax.plot(first.t, first.vec("d")[:, i], "k:", lw=1.2, label="d (model)")
            for label, r in with_dhat.items():
                ax.plot(r.t, r.vec("dhat")[:, i], lw=0.9, label=f"d̄ {label}")
            ax.set_ylabel(f"{'xyz'[i]} [N·m]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title(f"disturbance estimate d̄ and d {title}", fontsize=10)
        paths.append(_save(fig, out / "dhat.png"))
    return paths


def write(res: FlightResult, out, plots: bool = True) -> list[str]:
    """``timeseries.parquet``, ``metrics.json`` and (``plots``) the figures of one flight into ``out``."""
    output = out if isinstance(out, _files.Output) else _files.Output(out, "fly")
    res.to_parquet(output.path("timeseries.parquet"))
    info = {"flight": res.flight, "vehicle": res.vehicle, "controller": res.controller, **res.metrics}
    output.write_text("metrics.json", json.dumps(info, indent=2, allow_nan=True) + "\n")
    written = ["timeseries.parquet", "metrics.json"]
    if plots:
        title = f"({res.flight}, {res.vehicle}, {res.controller})"
        paths = figures({res.controller: res}, output.out, title)
        output.add(paths)
        written += [p.name for p in paths]
        from so3control import html

        output.add([html.build(output.out)])
        written.append("report.html")
    output.done()
    return written


def compare(flight: Flight, out, plots: bool = True, progress=None) -> list[dict]:
    """Fly SE3 and every listed controller; write ``results.csv``, ``report.md`` and figures."""
    output = _files.Output(out, "fly --compare")
    out = output.out
    labels = [SE3_LABEL] + [c.label for c in flight.controllers]
    results, rows = {}, []
    names = _files.distinct_names(labels, "controller")
    for label in labels:
        res = fly(flight, label)
        results[label] = res
        res.to_parquet(output.path(f"logs/{names[label]}.parquet"))
        rows.append({"flight": flight.name, "vehicle": flight.vehicle, "controller": label, **res.metrics,
                     "error_components_mm": error_components(res, flight.startup)})
        if progress:
            progress(label, res)
    cols = ["flight", "vehicle", "controller", "status"] + [m[0] for m in METRICS] + ["disturbance_rms"]
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(cols)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols])
    output.write_text("results.csv", text.getvalue())
    if plots:
        output.add(figures(results, out, f"({flight.name}, {flight.vehicle})"))
    output.write_text("report.md", report(flight, rows))
    if plots:
        from so3control import html

        output.add([html.build(output.out)])
    output.done()
    return rows


def error_components(res: FlightResult, startup: float):
    """Mean position error [mm] (3,) after the start-up along the velocity (+: ahead), across it
    (horizontal, +: left of travel) and vertically (+: above); None when the vehicle hardly moves."""
    m = res.t >= startup
    v = res.vec("v")[m]
    speed = np.linalg.norm(v, axis=1)
    if not m.any() or float(np.median(speed)) < 0.1:
        return None
    e = res.vec("e_x")[m]
    along = v / speed[:, None]
    left = np.cross([0.0, 0.0, 1.0], along)
    left /= np.maximum(np.linalg.norm(left, axis=1), 1e-12)[:, None]
    return [float(1e3 * np.mean(np.sum(e * along, axis=1))), float(1e3 * np.mean(np.sum(e * left, axis=1))),
            float(1e3 * np.mean(e[:, 2]))]


def _fmt(v) -> str:
    if not isinstance(v, float) or not math.isfinite(v):
        return "—"
    if v == 0:
        return "0"
    return f"{v:.3g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.2e}"


def report(flight: Flight, rows: list[dict]) -> str:
    """The comparison table (best value per column in bold) and what it says about SE3."""
    cols = [m[0] for m in METRICS]
    ok = [r for r in rows if r["status"] == "ok"]
    best = {c: min((r[c] for r in ok if math.isfinite(r[c])), default=None) for c in cols}
    lines = [f"# Flight `{flight.name}` on the {flight.vehicle}", "", " ".join(flight.description.split()), "",
             f"{flight.duration:g} s at {flight.control_rate_hz:g} Hz, aerodynamics {'on' if flight.aero else 'off'}, "
             f"wind {flight.wind['type']}, {len(flight.disturbances)} payload torque term(s); metrics after "
             f"t = {flight.startup:g} s. `se3` is RotorPy's SE3Control; every other row keeps its position loop and "
             "thrust and replaces only its moment. All fly RotorPy's `cmd_ctbm`. Smaller is better; best in **bold**.",
             "", "| metric | unit | meaning |", "|---|---|---|"]
    lines += [f"| {m} | {u} | {d} |" for m, u, d in METRICS]
    lines += ["", "| controller | status | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for r in rows:
        cells = [(f"**{_fmt(r[c])}**" if best[c] is not None and r[c] == best[c] else _fmt(r[c])) for c in cols]
        lines.append(f"| {r['controller']} | {r['status']} | " + " | ".join(cells) + " |")
    lines += ["", "![path](path3d.png) ![errors](errors.png)", "![rotor speeds](rotor_speeds.png)"]
    if any(math.isfinite(r["dhat_error_rms"]) for r in rows):
        lines.append("![d̄](dhat.png)")
    se3 = next(r for r in rows if r["controller"] == SE3_LABEL)
    wins = [(c, [r["controller"] for r in ok if r["controller"] != SE3_LABEL and r[c] > se3[c]])
            for c in ("position_rms_mm", "position_peak_mm", "attitude_rms_deg", "attitude_peak_deg")]
    lines += ["", "## Where SE3 is better, and why", ""]
    said = False
    for c, worse in wins:
        if worse and se3["status"] == "ok":
            said = True
            vals = {r["controller"]: r[c] for r in ok}
            others = ", ".join(f"{w} ({_fmt(vals[w])})" for w in worse)
            lines.append(f"- `{c}`: SE3's {_fmt(se3[c])} beats {others}.")
    if not said:
        lines.append("- Nowhere in position or attitude error on this flight.")
    comps = [(r["controller"], r.get("error_components_mm")) for r in ok]
    if any(c is not None for _, c in comps):
        lines += ["", "Mean position error after the start-up [mm], in the frame of travel:", "",
                  "| controller | along the velocity (+ ahead) | across (+ left) | vertical (+ up) |",
                  "|---|---|---|---|"]
        lines += [f"| {k} | {c[0]:.3g} | {c[1]:.3g} | {c[2]:.3g} |" for k, c in comps if c is not None]
    lines += ["", "Every row flies the same position loop (SE3's PD on position, without integral action); an "
              "attitude law only decides how closely the body follows the R_d that loop asks for, so SE3 can be "
              "better only in position, never by tracking R_d more closely."]
    if flight.aero:
        lines += ["", "With the aerodynamics on, parasitic drag and rotor drag (the H-force, ∝ rotor speed × "
                  "airspeed) are *forces* against the airspeed. No attitude law removes a force, and a PD position "
                  "loop leaves an error proportional to it: the rows that track R_d closely all show about the "
                  "same position error, behind the reference (the table above). SE3's own attitude loop lags R_d "
                  "(its attitude RMS above); on a turning path that lag alone displaces the vehicle (it is all of "
                  "SE3's position error on the drag-free circle), and when the two displacements point in roughly "
                  "opposite directions they partly cancel, so SE3 can end up nearer the path while tracking R_d "
                  "worse. That is two errors cancelling, not drag rejection: the cure is in the position loop "
                  "(an integral term, or the drag model fed forward), which no attitude law replaces. What the "
                  "disturbance-estimating law does reject are the aerodynamic *moments* (d̄ against d above)."]
    return "\n".join(lines) + "\n"
